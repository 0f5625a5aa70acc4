//! A simulated Magician that speaks the serial protocol over any byte
//! stream (an in-memory pipe, a pseudo-terminal), runs queued commands in
//! order with a motion-time model, raises a limit alarm on unreachable
//! targets, and tells a [`Workcell`] when the effector grasps or releases.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, DuplexStream};

use super::codec::{f32_at, Ctrl, FrameDecoder, Packet};
use super::protocol::{id, Pose, PtpMode, ALARM_BYTES};

/// What the arm acts on: told when the effector closes or opens.
pub trait Workcell: Send {
    /// The effector switched on (suction or grip) with its tip at `at` (robot mm).
    fn grasp(&mut self, at: [f32; 3]);
    /// The effector switched off with its tip at `at`.
    fn release(&mut self, at: [f32; 3]);
    /// The tip moved in a straight line from `from` to `to` (a MOVJ or MOVL
    /// move; JUMP moves lift clear). Low moves push what they meet.
    fn swept(&mut self, _from: [f32; 3], _to: [f32; 3]) {}
    /// The queue was stopped (StopExec or ForceStopExec) with the tip at `at`
    /// and `pending` commands not yet run.
    fn stopped(&mut self, _at: [f32; 3], _pending: usize) {}
}

/// Alarm bit raised for a target outside the arm's reach.
pub const ALARM_LIMIT: u16 = 0x40;

/// Queue slots of the simulated controller.
pub const QUEUE_SLOTS: u32 = 32;

/// Faults a test can inject while the arm runs.
#[derive(Debug, Default)]
pub struct Faults {
    /// Requests to swallow without a reply (the driver must resend).
    pub drop_requests: AtomicU32,
    /// Never reply again (a hung or unplugged controller).
    pub silent: AtomicBool,
    /// An alarm bit to raise at the next request, plus one (0 = none).
    pub raise_alarm: AtomicU32,
    /// Hand-guide the arm: its tip is at this x, y, z (mm) from the next request on.
    pub jog: Mutex<Option<[f32; 3]>>,
    /// Replies to precede by line noise ([`LINE_NOISE`]), which the driver
    /// must skip.
    pub noise_before_reply: AtomicU32,
    /// Close the link at the next request, unanswered (a cable pulled).
    pub hang_up: AtomicBool,
}

/// Bytes written before a reply by [`Faults::noise_before_reply`]: a lone
/// header byte, zeros and a frame start cut short.
pub const LINE_NOISE: [u8; 7] = [0x00, 0xAA, 0x13, 0xFF, 0x00, 0xAA, 0x55];

/// Counts one down from a fault counter; `true` when there was one to take.
fn take_one(counter: &AtomicU32) -> bool {
    counter.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1)).is_ok()
}

/// Counters the simulated arm keeps.
#[derive(Debug, Default)]
pub struct ArmCounters {
    /// Frames received intact.
    pub frames: AtomicU64,
    /// Queued commands executed.
    pub executed: AtomicU64,
    /// Model motion time of executed commands, microseconds.
    pub motion_us: AtomicU64,
}

/// How the simulated arm behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimArmConfig {
    /// Runs this many times faster than the motion-time model says.
    pub speedup: f64,
    /// Reachable XY radius from the base, mm.
    pub reach_mm: (f32, f32),
    /// Reachable z, mm.
    pub z_mm: (f32, f32),
    /// Value of the queue counter at power-on.
    pub first_index: u64,
    /// Time the effector valve or gripper takes, seconds.
    pub effector_s: f64,
    /// Time homing takes, seconds.
    pub home_s: f64,
}

impl Default for SimArmConfig {
    fn default() -> Self {
        Self {
            speedup: 1.0,
            reach_mm: (130.0, 320.0),
            z_mm: (-80.0, 160.0),
            first_index: 0,
            effector_s: 0.3,
            home_s: 4.0,
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Action {
    Move(PtpMode, [f32; 4]),
    Effector(bool),
    Home,
}

#[derive(Debug)]
struct Queued {
    index: u64,
    action: Action,
    seconds: f64,
}

#[derive(Debug, Clone, Copy)]
struct Speeds {
    xyz_velocity: f32,
    xyz_acceleration: f32,
    jump_height: f32,
    jump_z_limit: f32,
    velocity_ratio: f32,
    acceleration_ratio: f32,
}

/// Duration of a straight move of `d` mm with a trapezoidal speed profile.
fn trapezoid(d: f64, v: f64, a: f64) -> f64 {
    if d <= 0.0 {
        return 0.0;
    }
    if d < v * v / a {
        2.0 * (d / a).sqrt()
    } else {
        d / v + v / a
    }
}

/// The simulated controller.
pub struct SimulatedMagician {
    config: SimArmConfig,
    pose: Pose,
    queue: std::collections::VecDeque<Queued>,
    next_index: u64,
    current_index: u64,
    running: bool,
    head_start: Instant,
    alarms: [u8; ALARM_BYTES],
    speeds: Speeds,
    world: Option<Arc<Mutex<dyn Workcell>>>,
    faults: Arc<Faults>,
    counters: Arc<ArmCounters>,
}

impl std::fmt::Debug for SimulatedMagician {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimulatedMagician")
            .field("pose", &self.pose)
            .field("queued", &self.queue.len())
            .finish()
    }
}

/// Where the simulated arm rests after homing.
pub const HOME_POSE: Pose = Pose { x: 200.0, y: 0.0, z: 50.0, r: 0.0, joints: [0.0, 45.0, 45.0, 0.0] };

impl SimulatedMagician {
    /// A powered-on arm at its home pose; `world`, if any, hears grasps and releases.
    pub fn new(config: SimArmConfig, world: Option<Arc<Mutex<dyn Workcell>>>) -> Self {
        Self {
            config,
            pose: HOME_POSE,
            queue: Default::default(),
            next_index: config.first_index,
            current_index: config.first_index,
            running: false,
            head_start: Instant::now(),
            alarms: [0; ALARM_BYTES],
            speeds: Speeds {
                xyz_velocity: 100.0,
                xyz_acceleration: 100.0,
                jump_height: 20.0,
                jump_z_limit: 100.0,
                velocity_ratio: 50.0,
                acceleration_ratio: 50.0,
            },
            world,
            faults: Arc::new(Faults::default()),
            counters: Arc::new(ArmCounters::default()),
        }
    }

    /// The fault switches of this arm.
    pub fn faults(&self) -> Arc<Faults> {
        Arc::clone(&self.faults)
    }

    /// The counters of this arm.
    pub fn counters(&self) -> Arc<ArmCounters> {
        Arc::clone(&self.counters)
    }

    /// Serves the protocol on an in-memory pipe; returns the driver's end.
    pub fn spawn(self) -> (DuplexStream, tokio::task::JoinHandle<()>) {
        let (driver_end, arm_end) = tokio::io::duplex(4096);
        let task = tokio::spawn(async move {
            if let Err(e) = self.serve(arm_end).await {
                tracing::debug!("simulated arm stopped: {e}");
            }
        });
        (driver_end, task)
    }

    /// Answers frames on `io` until it closes.
    pub async fn serve<T: AsyncRead + AsyncWrite + Unpin>(mut self, mut io: T) -> std::io::Result<()> {
        let mut decoder = FrameDecoder::new();
        let mut chunk = [0u8; 512];
        loop {
            let n = io.read(&mut chunk).await?;
            if n == 0 {
                return Ok(());
            }
            decoder.extend(&chunk[..n]);
            while let Some(frame) = decoder.next_packet() {
                let Ok(packet) = frame else { continue };
                self.counters.frames.fetch_add(1, Ordering::Relaxed);
                if self.faults.hang_up.load(Ordering::Relaxed) {
                    return Ok(());
                }
                if self.faults.silent.load(Ordering::Relaxed) {
                    continue;
                }
                if take_one(&self.faults.drop_requests) {
                    continue;
                }
                if let Some([x, y, z]) = self.faults.jog.lock().ok().and_then(|mut j| j.take()) {
                    (self.pose.x, self.pose.y, self.pose.z) = (x, y, z);
                }
                let alarm = self.faults.raise_alarm.swap(0, Ordering::Relaxed);
                if alarm > 0 {
                    self.set_alarm((alarm - 1) as u16);
                }
                self.advance(Instant::now());
                if let Some(reply) = self.handle(&packet) {
                    if let Ok(bytes) = reply.encode() {
                        if take_one(&self.faults.noise_before_reply) {
                            io.write_all(&LINE_NOISE).await?;
                        }
                        io.write_all(&bytes).await?;
                    }
                }
            }
        }
    }

    fn set_alarm(&mut self, bit: u16) {
        let (byte, bit) = ((bit / 8) as usize, bit % 8);
        if byte < ALARM_BYTES {
            self.alarms[byte] |= 1 << bit;
        }
        // The controller stops executing on an alarm.
        self.running = false;
    }

    fn reachable(&self, [x, y, z, _]: [f32; 4]) -> bool {
        let radius = x.hypot(y);
        (self.config.reach_mm.0..=self.config.reach_mm.1).contains(&radius)
            && (self.config.z_mm.0..=self.config.z_mm.1).contains(&z)
            && [x, y, z].iter().all(|v| v.is_finite())
    }

    fn seconds(&self, action: &Action, from: Pose) -> f64 {
        let s = &self.speeds;
        let v = f64::from(s.xyz_velocity * s.velocity_ratio / 100.0).max(1.0);
        let a = f64::from(s.xyz_acceleration * s.acceleration_ratio / 100.0).max(1.0);
        match *action {
            Action::Home => self.config.home_s,
            Action::Effector(_) => self.config.effector_s,
            Action::Move(mode, [x, y, z, _]) => {
                let (fx, fy, fz) = (f64::from(from.x), f64::from(from.y), f64::from(from.z));
                let (x, y, z) = (f64::from(x), f64::from(y), f64::from(z));
                let horizontal = (x - fx).hypot(y - fy);
                match mode {
                    PtpMode::JumpXyz => {
                        let top = (fz.max(z) + f64::from(s.jump_height))
                            .min(f64::from(s.jump_z_limit))
                            .max(fz.max(z));
                        trapezoid(top - fz, v, a) + trapezoid(horizontal, v, a) + trapezoid(top - z, v, a)
                    }
                    PtpMode::MovjXyz | PtpMode::MovlXyz => trapezoid(horizontal.hypot(z - fz), v, a),
                }
            }
        }
    }

    /// Executes every queued command whose time has come.
    fn advance(&mut self, now: Instant) {
        while self.running {
            let Some(head) = self.queue.front() else { break };
            let finish =
                self.head_start + Duration::from_secs_f64(head.seconds / self.config.speedup.max(1e-6));
            if finish > now {
                break;
            }
            let Some(head) = self.queue.pop_front() else { break };
            self.head_start = finish;
            self.execute(&head);
        }
    }

    fn execute(&mut self, command: &Queued) {
        match command.action {
            Action::Move(_, target) => {
                if !self.reachable(target) {
                    self.set_alarm(ALARM_LIMIT);
                    return;
                }
                let from = [self.pose.x, self.pose.y, self.pose.z];
                self.pose.x = target[0];
                self.pose.y = target[1];
                self.pose.z = target[2];
                self.pose.r = target[3];
                if let (Action::Move(PtpMode::MovjXyz | PtpMode::MovlXyz, _), Some(world)) =
                    (command.action, &self.world)
                {
                    if let Ok(mut w) = world.lock() {
                        w.swept(from, [target[0], target[1], target[2]]);
                    }
                }
            }
            Action::Home => self.pose = HOME_POSE,
            Action::Effector(on) => {
                if let Some(world) = &self.world {
                    if let Ok(mut w) = world.lock() {
                        let at = [self.pose.x, self.pose.y, self.pose.z];
                        if on {
                            w.grasp(at);
                        } else {
                            w.release(at);
                        }
                    }
                }
            }
        }
        self.current_index = command.index;
        self.counters.executed.fetch_add(1, Ordering::Relaxed);
        self.counters.motion_us.fetch_add((command.seconds * 1e6) as u64, Ordering::Relaxed);
    }

    fn enqueue(&mut self, action: Action) -> Packet {
        let from = self.queue.iter().rev().find_map(|q| match q.action {
            Action::Move(_, t) => Some(Pose { x: t[0], y: t[1], z: t[2], r: t[3], ..self.pose }),
            Action::Home => Some(HOME_POSE),
            Action::Effector(_) => None,
        });
        let seconds = self.seconds(&action, from.unwrap_or(self.pose));
        if self.queue.is_empty() {
            self.head_start = Instant::now();
        }
        self.next_index += 1;
        let index = self.next_index;
        self.queue.push_back(Queued { index, action, seconds });
        Packet::new(0, Ctrl::SET_QUEUED, index.to_le_bytes().to_vec())
    }

    fn handle(&mut self, p: &Packet) -> Option<Packet> {
        let queued_full = p.ctrl.is_queued() && self.queue.len() >= QUEUE_SLOTS as usize;
        let reply = |params: Vec<u8>| Some(Packet::new(p.id, p.ctrl, params));
        let f = |i| f32_at(&p.params, i).unwrap_or(f32::NAN);
        match (p.id, p.ctrl.is_write()) {
            (id::GET_POSE, false) => reply(self.pose.to_params()),
            (id::ALARMS, false) => reply(self.alarms.to_vec()),
            (id::ALARMS, true) | (id::CLEAR_ALARMS_ALT, true) => {
                self.alarms = [0; ALARM_BYTES];
                reply(vec![])
            }
            (id::QUEUE_CURRENT_INDEX, false) => reply(self.current_index.to_le_bytes().to_vec()),
            (id::QUEUE_LEFT_SPACE, false) => {
                reply((QUEUE_SLOTS.saturating_sub(self.queue.len() as u32)).to_le_bytes().to_vec())
            }
            (id::QUEUE_START, true) => {
                if !self.running {
                    self.running = true;
                    self.head_start = Instant::now();
                }
                reply(vec![])
            }
            (id::QUEUE_STOP, true) | (id::QUEUE_FORCE_STOP, true) => {
                self.running = false;
                if let Some(world) = &self.world {
                    if let Ok(mut w) = world.lock() {
                        w.stopped([self.pose.x, self.pose.y, self.pose.z], self.queue.len());
                    }
                }
                reply(vec![])
            }
            (id::QUEUE_CLEAR, true) => {
                self.queue.clear();
                reply(vec![])
            }
            (id::PTP_JOINT_PARAMS, true) => reply(vec![]),
            (id::PTP_COORDINATE_PARAMS, true) => {
                self.speeds.xyz_velocity = f(0);
                self.speeds.xyz_acceleration = f(2);
                reply(vec![])
            }
            (id::PTP_JUMP_PARAMS, true) => {
                self.speeds.jump_height = f(0);
                self.speeds.jump_z_limit = f(1);
                reply(vec![])
            }
            (id::PTP_COMMON_PARAMS, true) => {
                self.speeds.velocity_ratio = f(0);
                self.speeds.acceleration_ratio = f(1);
                reply(vec![])
            }
            _ if queued_full => None,
            (id::HOME, true) => self.enqueue(Action::Home).into_reply(p),
            (id::SUCTION | id::GRIPPER, true) => {
                let on = p.params.get(1).copied().unwrap_or(0) != 0;
                if p.ctrl.is_queued() {
                    self.enqueue(Action::Effector(on)).into_reply(p)
                } else {
                    self.execute_now(Action::Effector(on));
                    reply(vec![])
                }
            }
            (id::PTP, true) => {
                let mode = PtpMode::from_byte(p.params.first().copied()?)?;
                let at = |i: usize| {
                    p.params
                        .get(1 + i * 4..5 + i * 4)
                        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                        .unwrap_or(f32::NAN)
                };
                self.enqueue(Action::Move(mode, [at(0), at(1), at(2), at(3)])).into_reply(p)
            }
            _ => None,
        }
    }

    fn execute_now(&mut self, action: Action) {
        let index = self.current_index;
        self.execute(&Queued { index, action, seconds: 0.0 });
    }
}

trait IntoReply {
    fn into_reply(self, request: &Packet) -> Option<Packet>;
}

impl IntoReply for Packet {
    fn into_reply(self, request: &Packet) -> Option<Packet> {
        Some(Packet::new(request.id, request.ctrl, self.params))
    }
}
