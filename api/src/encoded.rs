//! Whether an encoded frame (PNG or JPEG) arrived whole, checked before
//! it is decoded.
//!
//! Decoders forgive: a JPEG cut in half decodes without complaint into a
//! frame whose lower part is grey, and a cell could pick from it. So the
//! server and the cell's camera refuse a frame whose structure ends early:
//!
//! - PNG: the chunks must run from the signature to `IEND`, each one inside
//!   the bytes.
//! - JPEG: the marker segments must run from `SOI` to `EOI`, each inside
//!   the bytes, and every scan's entropy-coded data must end in a marker.
//!
//! Bytes after the end (some cameras pad) are allowed. Whether the pixels
//! themselves are well coded is the decoder's to say.

/// Why a frame is not whole.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Incomplete(pub String);

impl std::fmt::Display for Incomplete {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Incomplete {}

/// The 8-byte PNG signature.
const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1A, b'\n'];

/// A JPEG's start-of-image marker.
const JPEG_SOI: [u8; 2] = [0xFF, 0xD8];

/// Checks a PNG or a JPEG, told apart by their first bytes, with
/// [`check_png`] or [`check_jpeg`]; other bytes pass (their decoder judges them).
pub fn check_complete(bytes: &[u8]) -> Result<(), Incomplete> {
    if bytes.starts_with(&PNG_SIGNATURE) {
        check_png(bytes)
    } else if bytes.starts_with(&JPEG_SOI) {
        check_jpeg(bytes)
    } else {
        Ok(())
    }
}

/// Checks that `bytes` are a PNG whose chunks run whole to `IEND`.
pub fn check_png(bytes: &[u8]) -> Result<(), Incomplete> {
    if !bytes.starts_with(&PNG_SIGNATURE) {
        return Err(Incomplete("not a PNG (no PNG signature)".into()));
    }
    let mut at = PNG_SIGNATURE.len();
    loop {
        let Some(header) = bytes.get(at..at + 8) else {
            return Err(Incomplete(format!("the PNG ends at byte {} before its IEND chunk", bytes.len())));
        };
        let length = u32::from_be_bytes([header[0], header[1], header[2], header[3]]) as usize;
        let end = at.saturating_add(12).saturating_add(length);
        if end > bytes.len() {
            let name = String::from_utf8_lossy(&header[4..8]).into_owned();
            return Err(Incomplete(format!(
                "the PNG is cut short: its {name} chunk needs {end} bytes, the body has {}",
                bytes.len()
            )));
        }
        if &header[4..8] == b"IEND" {
            return Ok(());
        }
        at = end;
    }
}

/// Checks that `bytes` are a JPEG whose segments and scans run whole to `EOI`.
pub fn check_jpeg(bytes: &[u8]) -> Result<(), Incomplete> {
    if !bytes.starts_with(&JPEG_SOI) {
        return Err(Incomplete("not a JPEG (no start-of-image marker)".into()));
    }
    let cut = || Incomplete(format!("the JPEG ends at byte {} before its end-of-image marker", bytes.len()));
    let mut at = 2;
    loop {
        // A marker: 0xFF, any fill bytes 0xFF, then its code.
        if bytes.get(at) != Some(&0xFF) {
            return Err(match bytes.get(at) {
                None => cut(),
                Some(b) => Incomplete(format!("the JPEG has {b:#04x} at byte {at} where a marker should be")),
            });
        }
        while bytes.get(at) == Some(&0xFF) {
            at += 1;
        }
        let code = *bytes.get(at).ok_or_else(cut)?;
        at += 1;
        match code {
            0xD9 => return Ok(()),
            // Markers without a length: TEM and the restart markers.
            0x01 | 0xD0..=0xD7 => continue,
            _ => {}
        }
        let length = match bytes.get(at..at + 2) {
            Some(l) => usize::from(u16::from_be_bytes([l[0], l[1]])),
            None => return Err(cut()),
        };
        if length < 2 || at + length > bytes.len() {
            return Err(cut());
        }
        at += length;
        if code == 0xDA {
            at = end_of_scan(bytes, at).ok_or_else(cut)?;
        }
    }
}

/// Where the entropy-coded data that starts at `at` ends: the offset of the
/// next marker that is neither a stuffed zero nor a restart marker.
fn end_of_scan(bytes: &[u8], mut at: usize) -> Option<usize> {
    loop {
        let ff = at + bytes.get(at..)?.iter().position(|&b| b == 0xFF)?;
        match *bytes.get(ff + 1)? {
            0x00 | 0xD0..=0xD7 => at = ff + 2,
            _ => return Some(ff),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny baseline JPEG: SOI, an APP0, a quantisation table, a frame
    /// header, a Huffman table, one scan with stuffing and a restart
    /// marker in its data, EOI. Structure only; no decoder reads it here.
    fn jpeg() -> Vec<u8> {
        let mut b = vec![0xFF, 0xD8];
        b.extend([0xFF, 0xE0, 0x00, 0x06, b'J', b'F', b'I', b'F']);
        b.extend([0xFF, 0xDB, 0x00, 0x04, 0x00, 0x01]);
        b.extend([0xFF, 0xC0, 0x00, 0x05, 8, 0, 1]);
        b.extend([0xFF, 0xC4, 0x00, 0x03, 0x00]);
        b.extend([0xFF, 0xDA, 0x00, 0x03, 0x01]);
        b.extend([0x12, 0xFF, 0x00, 0x34, 0xFF, 0xD0, 0x56, 0x78]);
        b.extend([0xFF, 0xD9]);
        b
    }

    fn png() -> Vec<u8> {
        let mut b = PNG_SIGNATURE.to_vec();
        let chunk = |b: &mut Vec<u8>, name: &[u8; 4], data: &[u8]| {
            b.extend((data.len() as u32).to_be_bytes());
            b.extend(name);
            b.extend(data);
            b.extend([0, 0, 0, 0]);
        };
        chunk(&mut b, b"IHDR", &[0; 13]);
        chunk(&mut b, b"IDAT", &[7; 40]);
        chunk(&mut b, b"IEND", &[]);
        b
    }

    #[test]
    fn whole_frames_pass_and_padding_after_the_end_is_allowed() {
        assert_eq!(check_jpeg(&jpeg()), Ok(()));
        assert_eq!(check_png(&png()), Ok(()));
        let mut padded = jpeg();
        padded.extend([0u8; 16]);
        assert_eq!(check_jpeg(&padded), Ok(()));
    }

    #[test]
    fn a_frame_cut_anywhere_is_refused() {
        let (j, p) = (jpeg(), png());
        for n in 0..j.len() {
            assert!(check_jpeg(&j[..n]).is_err(), "JPEG cut at {n}");
        }
        for n in 0..p.len() {
            assert!(check_png(&p[..n]).is_err(), "PNG cut at {n}");
        }
    }

    #[test]
    fn an_end_marker_inside_the_scan_data_does_not_count() {
        // An embedded thumbnail's EOI lies inside APP1; only the scan's own end counts.
        let mut b = vec![0xFF, 0xD8, 0xFF, 0xE1, 0x00, 0x06, 0xFF, 0xD8, 0xFF, 0xD9];
        b.extend([0xFF, 0xDA, 0x00, 0x03, 0x01, 0x11, 0x22]);
        assert!(check_jpeg(&b).is_err(), "the scan never ends");
        b.extend([0xFF, 0xD9]);
        assert_eq!(check_jpeg(&b), Ok(()));
    }

    #[test]
    fn check_complete_tells_the_formats_apart() {
        assert_eq!(check_complete(&jpeg()), Ok(()));
        assert_eq!(check_complete(&png()), Ok(()));
        assert!(check_complete(&jpeg()[..10]).is_err() && check_complete(&png()[..20]).is_err());
        assert_eq!(check_complete(b"P5 4 4 255"), Ok(()), "PGM is its decoder's to judge");
    }

    #[test]
    fn other_formats_are_named_as_such() {
        assert!(check_jpeg(b"GIF89a").expect_err("a GIF").0.contains("not a JPEG"));
        assert!(check_png(&jpeg()).expect_err("a JPEG").0.contains("not a PNG"));
    }
}
