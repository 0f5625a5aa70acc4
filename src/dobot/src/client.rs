//! The Magician driver: one command in flight, a reply timeout with resend,
//! queued-command completion by `current ≥ target` on u64.

use std::time::Duration;

use thiserror::Error;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

use super::codec::{u64_at_start, CodecError, FrameDecoder, Packet};
use super::protocol::{id, request, MotionParams, Pose, PtpMode, ALARM_BYTES};

/// What goes wrong talking to the arm.
#[derive(Debug, Error)]
pub enum RobotError {
    /// No matching reply after every resend.
    #[error("the arm did not answer command {id} within {timeout_ms} ms ({attempts} attempts): check the USB cable and power")]
    Timeout {
        /// Command id.
        id: u8,
        /// Per-attempt timeout.
        timeout_ms: u64,
        /// Attempts made.
        attempts: u32,
    },
    /// The serial port failed or closed.
    #[error("serial link: {0}")]
    Io(#[from] std::io::Error),
    /// The port closed (unplugged).
    #[error("the serial port closed (arm unplugged?)")]
    Closed,
    /// A frame could not be built.
    #[error("frame: {0}")]
    Codec(#[from] CodecError),
    /// A reply too short for its command.
    #[error("reply to command {id} has {len} parameter bytes, expected {expected}")]
    ShortReply {
        /// Command id.
        id: u8,
        /// Bytes received.
        len: usize,
        /// Bytes needed.
        expected: usize,
    },
    /// The controller raised alarms (a limit, a collision…).
    #[error("the arm raised alarms {0:?} (bit numbers): clear them after checking the cell")]
    Alarm(Vec<u16>),
    /// The queue did not reach a command's index in time.
    #[error("queued command {target} not done after {waited_ms} ms (controller at {current})")]
    MotionTimeout {
        /// The index waited for.
        target: u64,
        /// The controller's index at the end.
        current: u64,
        /// How long it waited.
        waited_ms: u64,
    },
    /// The controller's queue is full.
    #[error("the controller's command queue is full")]
    QueueFull,
    /// A target refused before anything moved.
    #[error("target refused: {0}")]
    Refused(String),
}

/// Link counters, for status pages and tests.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct LinkStats {
    /// Requests sent (first attempts).
    pub requests: u64,
    /// Requests sent again after a timeout.
    pub resends: u64,
    /// Frames dropped for bad checksums or lengths.
    pub bad_frames: u64,
    /// Replies whose id did not match the request.
    pub mismatched: u64,
}

/// Timeouts of the driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverTimeouts {
    /// Wait for a reply before resending (the vendor's 3 s).
    pub reply: Duration,
    /// Attempts per command, first one included.
    pub attempts: u32,
    /// Polling interval while waiting for queued commands.
    pub poll: Duration,
}

impl Default for DriverTimeouts {
    fn default() -> Self {
        Self { reply: Duration::from_millis(3000), attempts: 3, poll: Duration::from_millis(20) }
    }
}

/// End effectors the driver can drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Effector {
    /// The suction cup.
    Suction,
    /// The soft gripper.
    Gripper,
}

/// A Magician on any byte stream: a serial port, a pseudo-terminal, an
/// in-memory pipe to the simulated arm.
#[derive(Debug)]
pub struct Magician<T> {
    io: T,
    decoder: FrameDecoder,
    timeouts: DriverTimeouts,
    stats: LinkStats,
}

impl<T: AsyncRead + AsyncWrite + Unpin + Send> Magician<T> {
    /// A driver over `io`.
    pub fn new(io: T, timeouts: DriverTimeouts) -> Self {
        Self { io, decoder: FrameDecoder::new(), timeouts, stats: LinkStats::default() }
    }

    /// Link counters so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Sends `packet` and waits for the reply with its id, resending after
    /// each timeout. Replies with another id (late answers to an earlier
    /// attempt) are skipped.
    pub async fn request(&mut self, packet: &Packet) -> Result<Packet, RobotError> {
        let bytes = packet.encode()?;
        self.stats.requests += 1;
        for attempt in 0..self.timeouts.attempts.max(1) {
            if attempt > 0 {
                self.stats.resends += 1;
                tracing::warn!(id = packet.id, attempt, "no reply from the arm; resending");
            }
            self.io.write_all(&bytes).await?;
            self.io.flush().await?;
            match tokio::time::timeout(self.timeouts.reply, self.read_reply(packet.id)).await {
                Ok(reply) => return reply,
                Err(_elapsed) => continue,
            }
        }
        Err(RobotError::Timeout {
            id: packet.id,
            timeout_ms: self.timeouts.reply.as_millis() as u64,
            attempts: self.timeouts.attempts.max(1),
        })
    }

    async fn read_reply(&mut self, want: u8) -> Result<Packet, RobotError> {
        let mut chunk = [0u8; 256];
        loop {
            while let Some(frame) = self.decoder.next_packet() {
                match frame {
                    Ok(p) if p.id == want => return Ok(p),
                    Ok(_) => self.stats.mismatched += 1,
                    Err(_) => self.stats.bad_frames += 1,
                }
            }
            let n = self.io.read(&mut chunk).await?;
            if n == 0 {
                return Err(RobotError::Closed);
            }
            self.decoder.extend(&chunk[..n]);
        }
    }

    fn expect_len(reply: &Packet, expected: usize) -> Result<(), RobotError> {
        if reply.params.len() < expected {
            return Err(RobotError::ShortReply { id: reply.id, len: reply.params.len(), expected });
        }
        Ok(())
    }

    async fn queued(&mut self, packet: &Packet) -> Result<u64, RobotError> {
        let reply = self.request(packet).await?;
        Self::expect_len(&reply, 8)?;
        u64_at_start(&reply.params).ok_or(RobotError::ShortReply { id: reply.id, len: 0, expected: 8 })
    }

    /// GetPose.
    pub async fn pose(&mut self) -> Result<Pose, RobotError> {
        let reply = self.request(&request::get_pose()).await?;
        Self::expect_len(&reply, 32)?;
        Pose::from_params(&reply.params).ok_or(RobotError::ShortReply { id: reply.id, len: 0, expected: 32 })
    }

    /// The alarm bits that are set.
    pub async fn alarms(&mut self) -> Result<Vec<u16>, RobotError> {
        let reply = self.request(&request::get_alarms()).await?;
        let bits = reply.params.iter().take(ALARM_BYTES).enumerate().flat_map(|(byte, v)| {
            (0..8).filter(move |bit| v & (1 << bit) != 0).map(move |bit| (byte * 8 + bit) as u16)
        });
        Ok(bits.collect())
    }

    /// Clears every alarm.
    pub async fn clear_alarms(&mut self) -> Result<(), RobotError> {
        self.request(&request::clear_alarms()).await.map(|_| ())
    }

    /// Starts, stops, force-stops or clears the queue (`id::QUEUE_*`).
    pub async fn queue_control(&mut self, command: u8) -> Result<(), RobotError> {
        self.request(&request::queue_control(command)).await.map(|_| ())
    }

    /// The controller's count of finished queued commands.
    pub async fn current_index(&mut self) -> Result<u64, RobotError> {
        let reply = self.request(&request::current_index()).await?;
        Self::expect_len(&reply, 8)?;
        u64_at_start(&reply.params).ok_or(RobotError::ShortReply { id: reply.id, len: 0, expected: 8 })
    }

    /// Free slots in the controller's queue.
    pub async fn left_space(&mut self) -> Result<u32, RobotError> {
        let reply = self.request(&request::left_space()).await?;
        Self::expect_len(&reply, 4)?;
        let b = &reply.params;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// Queues `packet` after checking there is room; returns its queue index.
    pub async fn enqueue(&mut self, packet: &Packet) -> Result<u64, RobotError> {
        if self.left_space().await? == 0 {
            return Err(RobotError::QueueFull);
        }
        self.queued(packet).await
    }

    /// Queues a point-to-point move.
    pub async fn ptp(&mut self, mode: PtpMode, x: f32, y: f32, z: f32, r: f32) -> Result<u64, RobotError> {
        self.enqueue(&request::ptp(mode, x, y, z, r)).await
    }

    /// Queues the end effector on or off.
    pub async fn effector(&mut self, effector: Effector, on: bool) -> Result<u64, RobotError> {
        let packet = match effector {
            Effector::Suction => request::suction(on),
            Effector::Gripper => request::gripper(on),
        };
        self.enqueue(&packet).await
    }

    /// Waits until the controller's index reaches `target` (`≥`, on u64:
    /// the counter may step past it), failing on alarms or after `limit`.
    pub async fn wait_for(&mut self, target: u64, limit: Duration) -> Result<(), RobotError> {
        let started = tokio::time::Instant::now();
        loop {
            let current = self.current_index().await?;
            if current >= target {
                return Ok(());
            }
            let alarms = self.alarms().await?;
            if !alarms.is_empty() {
                return Err(RobotError::Alarm(alarms));
            }
            if started.elapsed() >= limit {
                return Err(RobotError::MotionTimeout {
                    target,
                    current,
                    waited_ms: started.elapsed().as_millis() as u64,
                });
            }
            tokio::time::sleep(self.timeouts.poll).await;
        }
    }

    /// The usual start-up: start the queue, clear it, send the motion
    /// parameters, read the pose. Alarms left from before are reported, not
    /// cleared: a person should look first.
    pub async fn start_up(&mut self, motion: &MotionParams) -> Result<Pose, RobotError> {
        self.queue_control(id::QUEUE_START).await?;
        self.queue_control(id::QUEUE_CLEAR).await?;
        for packet in request::motion_params(motion) {
            self.request(&packet).await?;
        }
        let alarms = self.alarms().await?;
        if !alarms.is_empty() {
            return Err(RobotError::Alarm(alarms));
        }
        self.pose().await
    }

    /// Homes the arm and waits for it.
    pub async fn home(&mut self, limit: Duration) -> Result<(), RobotError> {
        let index = self.enqueue(&request::home()).await?;
        self.wait_for(index, limit).await
    }

    /// Stops the arm where it is: force-stop the queue and clear it. The
    /// effector is left as it is, so a held part is not dropped mid-air.
    pub async fn emergency_stop(&mut self) -> Result<(), RobotError> {
        self.queue_control(id::QUEUE_FORCE_STOP).await?;
        self.queue_control(id::QUEUE_CLEAR).await
    }
}
