//! The Magician's serial frame: `AA AA len id ctrl params… checksum`.
//!
//! `len` is 2 + the number of parameter bytes; the checksum makes
//! `id + ctrl + Σparams + checksum` zero modulo 256. [`FrameDecoder`]
//! reassembles frames from a byte stream and resynchronises on garbage.

use thiserror::Error;

/// The two header bytes of every frame.
pub const HEADER: [u8; 2] = [0xAA, 0xAA];

/// Most parameter bytes a frame can carry (`len` must stay below `0xAA`).
pub const MAX_PARAMS: usize = 0xAA - 1 - 2;

/// The control byte: bit 0 write (set), bit 1 queued.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Ctrl(pub u8);

impl Ctrl {
    /// A read (get) command, executed at once.
    pub const GET: Ctrl = Ctrl(0);
    /// A write (set) command, executed at once.
    pub const SET: Ctrl = Ctrl(1);
    /// A write command put on the controller's motion queue.
    pub const SET_QUEUED: Ctrl = Ctrl(3);

    /// Whether the command writes (sets) rather than reads.
    pub fn is_write(self) -> bool {
        self.0 & 1 != 0
    }

    /// Whether the command goes on the queue.
    pub fn is_queued(self) -> bool {
        self.0 & 2 != 0
    }
}

/// One frame, either direction.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Packet {
    /// Command id.
    pub id: u8,
    /// Read/write and queued bits.
    pub ctrl: Ctrl,
    /// Little-endian parameter bytes.
    pub params: Vec<u8>,
}

/// Why bytes are not a frame.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CodecError {
    /// More parameters than the one-byte length allows.
    #[error("{0} parameter bytes do not fit in a frame (at most {MAX_PARAMS})")]
    TooLong(usize),
    /// The checksum byte does not match the frame.
    #[error("checksum mismatch on command {id}: frame says {got:#04x}, content gives {want:#04x}")]
    Checksum {
        /// Command id of the damaged frame.
        id: u8,
        /// The checksum byte received.
        got: u8,
        /// The checksum of what was received.
        want: u8,
    },
    /// A length byte below 2 or at/above 0xAA.
    #[error("invalid length byte {0:#04x}")]
    BadLength(u8),
}

/// The checksum of a frame with this content.
pub fn checksum(id: u8, ctrl: Ctrl, params: &[u8]) -> u8 {
    let sum = params.iter().fold(id.wrapping_add(ctrl.0), |acc, b| acc.wrapping_add(*b));
    0u8.wrapping_sub(sum)
}

impl Packet {
    /// A frame of command `id` with `params`.
    pub fn new(id: u8, ctrl: Ctrl, params: Vec<u8>) -> Self {
        Self { id, ctrl, params }
    }

    /// The bytes on the wire.
    pub fn encode(&self) -> Result<Vec<u8>, CodecError> {
        if self.params.len() > MAX_PARAMS {
            return Err(CodecError::TooLong(self.params.len()));
        }
        let mut out = Vec::with_capacity(6 + self.params.len());
        out.extend_from_slice(&HEADER);
        out.push(2 + self.params.len() as u8);
        out.push(self.id);
        out.push(self.ctrl.0);
        out.extend_from_slice(&self.params);
        out.push(checksum(self.id, self.ctrl, &self.params));
        Ok(out)
    }
}

/// Reassembles frames from a byte stream.
#[derive(Debug, Default)]
pub struct FrameDecoder {
    buffer: Vec<u8>,
}

impl FrameDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends received bytes.
    pub fn extend(&mut self, bytes: &[u8]) {
        self.buffer.extend_from_slice(bytes);
    }

    /// Bytes received but not yet part of a returned frame.
    pub fn pending(&self) -> usize {
        self.buffer.len()
    }

    /// The next complete frame, `None` when more bytes are needed. A damaged
    /// frame is reported once and skipped (the decoder resynchronises on the
    /// next header), so the caller can go on reading.
    pub fn next_packet(&mut self) -> Option<Result<Packet, CodecError>> {
        loop {
            let start = self.buffer.windows(2).position(|w| w == HEADER);
            match start {
                None => {
                    // Keep a trailing 0xAA: it may be the first header byte.
                    let keep = usize::from(self.buffer.last() == Some(&0xAA));
                    let drop = self.buffer.len() - keep;
                    self.buffer.drain(..drop);
                    return None;
                }
                Some(s) => {
                    self.buffer.drain(..s);
                }
            }
            if self.buffer.len() < 3 {
                return None;
            }
            let len = self.buffer[2];
            if !(2..0xAA).contains(&len) {
                // `AA AA AA …`: the length byte may really be a header byte.
                self.buffer.drain(..1);
                if len == 0xAA {
                    continue;
                }
                return Some(Err(CodecError::BadLength(len)));
            }
            let total = 3 + len as usize + 1;
            if self.buffer.len() < total {
                return None;
            }
            let id = self.buffer[3];
            let ctrl = Ctrl(self.buffer[4]);
            let params = self.buffer[5..total - 1].to_vec();
            let got = self.buffer[total - 1];
            let want = checksum(id, ctrl, &params);
            if got != want {
                self.buffer.drain(..2);
                return Some(Err(CodecError::Checksum { id, got, want }));
            }
            self.buffer.drain(..total);
            return Some(Ok(Packet { id, ctrl, params }));
        }
    }
}

/// Little-endian readers over reply parameters.
pub(crate) fn f32_at(params: &[u8], index: usize) -> Option<f32> {
    let bytes = params.get(index * 4..index * 4 + 4)?;
    Some(f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
}

/// The u64 at the start of `params` (a queue index).
pub(crate) fn u64_at_start(params: &[u8]) -> Option<u64> {
    let bytes: [u8; 8] = params.get(..8)?.try_into().ok()?;
    Some(u64::from_le_bytes(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace().map(|b| u8::from_str_radix(b, 16).expect("hex")).collect()
    }

    #[test]
    fn worked_examples_from_the_protocol_notes() {
        assert_eq!(Packet::new(10, Ctrl::GET, vec![]).encode().expect("fits"), hex("AA AA 02 0A 00 F6"));
        assert_eq!(Packet::new(240, Ctrl::SET, vec![]).encode().expect("fits"), hex("AA AA 02 F0 01 0F"));
        let mut ptp = vec![1u8];
        for v in [250.0f32, 0.0, 0.0, 0.0] {
            ptp.extend_from_slice(&v.to_le_bytes());
        }
        let mut expected = hex("AA AA 13 54 03 01 00 00 7A 43");
        expected.extend([0u8; 12]);
        expected.push(0xEB);
        assert_eq!(Packet::new(84, Ctrl::SET_QUEUED, ptp).encode().expect("fits"), expected);
        assert_eq!(
            Packet::new(62, Ctrl::SET_QUEUED, vec![1, 1]).encode().expect("fits"),
            hex("AA AA 04 3E 03 01 01 BD")
        );
    }

    #[test]
    fn decoder_resynchronises_after_garbage_and_a_bad_checksum() {
        let mut d = FrameDecoder::new();
        let good = Packet::new(10, Ctrl::GET, vec![]).encode().expect("fits");
        let mut bad = Packet::new(84, Ctrl::SET_QUEUED, vec![1, 2, 3]).encode().expect("fits");
        *bad.last_mut().expect("nonempty") ^= 0x55;
        d.extend(&[0x00, 0x13, 0xAA]);
        d.extend(&bad);
        d.extend(&good[..3]);
        assert!(matches!(d.next_packet(), Some(Err(CodecError::Checksum { id: 84, .. }))));
        assert_eq!(d.next_packet(), None, "half a frame waits for more");
        d.extend(&good[3..]);
        assert_eq!(d.next_packet(), Some(Ok(Packet::new(10, Ctrl::GET, vec![]))));
        assert_eq!(d.next_packet(), None);
        assert_eq!(d.pending(), 0);
    }

    #[test]
    fn oversized_params_are_refused() {
        assert_eq!(Packet::new(1, Ctrl::SET, vec![0; 200]).encode(), Err(CodecError::TooLong(200)));
        assert!(Packet::new(1, Ctrl::SET, vec![0; MAX_PARAMS]).encode().is_ok());
    }

    proptest! {
        #[test]
        fn frames_round_trip_through_any_split(
            packets in prop::collection::vec((any::<u8>(), 0u8..4, prop::collection::vec(any::<u8>(), 0..40)), 1..6),
            split in 1usize..17,
            noise in prop::collection::vec(0u8..0xA9, 0..8),
        ) {
            let packets: Vec<Packet> = packets.into_iter().map(|(id, c, p)| Packet::new(id, Ctrl(c), p)).collect();
            let mut wire = noise.clone();
            for p in &packets {
                wire.extend(p.encode().expect("fits"));
            }
            let mut d = FrameDecoder::new();
            let mut got = Vec::new();
            for chunk in wire.chunks(split) {
                d.extend(chunk);
                while let Some(r) = d.next_packet() {
                    got.push(r.expect("intact frames decode"));
                }
            }
            prop_assert_eq!(&got, &packets);
            for frame in packets.iter().map(|p| p.encode().expect("fits")) {
                let sum = frame[3..].iter().fold(0u8, |a, b| a.wrapping_add(*b));
                prop_assert_eq!(sum, 0, "id..checksum sums to zero");
            }
        }
    }
}
