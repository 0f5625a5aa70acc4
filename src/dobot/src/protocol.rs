//! Command ids and parameter layouts of the Magician protocol.

use super::codec::{f32_at, Ctrl, Packet};

/// Command ids used by the driver.
pub mod id {
    /// GetPose: x, y, z, r, j1..j4.
    pub const GET_POSE: u8 = 10;
    /// GetAlarmsState (read) / ClearAllAlarmsState (write, vendor DLL).
    pub const ALARMS: u8 = 20;
    /// ClearAllAlarmsState as pydobot sends it.
    pub const CLEAR_ALARMS_ALT: u8 = 21;
    /// SetHOMECmd.
    pub const HOME: u8 = 31;
    /// SetEndEffectorSuctionCup.
    pub const SUCTION: u8 = 62;
    /// SetEndEffectorGripper.
    pub const GRIPPER: u8 = 63;
    /// SetPTPJointParams.
    pub const PTP_JOINT_PARAMS: u8 = 80;
    /// SetPTPCoordinateParams.
    pub const PTP_COORDINATE_PARAMS: u8 = 81;
    /// SetPTPJumpParams.
    pub const PTP_JUMP_PARAMS: u8 = 82;
    /// SetPTPCommonParams.
    pub const PTP_COMMON_PARAMS: u8 = 83;
    /// SetPTPCmd.
    pub const PTP: u8 = 84;
    /// SetQueuedCmdStartExec.
    pub const QUEUE_START: u8 = 240;
    /// SetQueuedCmdStopExec.
    pub const QUEUE_STOP: u8 = 241;
    /// SetQueuedCmdForceStopExec.
    pub const QUEUE_FORCE_STOP: u8 = 242;
    /// SetQueuedCmdClear.
    pub const QUEUE_CLEAR: u8 = 245;
    /// GetQueuedCmdCurrentIndex.
    pub const QUEUE_CURRENT_INDEX: u8 = 246;
    /// GetQueuedCmdLeftSpace.
    pub const QUEUE_LEFT_SPACE: u8 = 247;
}

/// Bytes of the alarm bit array.
pub const ALARM_BYTES: usize = 16;

/// SetPTPCmd's motion modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum PtpMode {
    /// Lift, traverse, lower: the pick motion.
    JumpXyz = 0,
    /// Joint-interpolated move to a Cartesian target.
    MovjXyz = 1,
    /// Straight-line move to a Cartesian target.
    MovlXyz = 2,
}

impl PtpMode {
    /// The mode with this wire value, if the driver knows it.
    pub fn from_byte(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::JumpXyz),
            1 => Some(Self::MovjXyz),
            2 => Some(Self::MovlXyz),
            _ => None,
        }
    }
}

/// The arm's pose as GetPose reports it.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// Cartesian x, mm.
    pub x: f32,
    /// Cartesian y, mm.
    pub y: f32,
    /// Cartesian z, mm.
    pub z: f32,
    /// End-effector rotation, degrees.
    pub r: f32,
    /// Joint angles j1..j4, degrees.
    pub joints: [f32; 4],
}

impl Pose {
    /// Parses GetPose's 8 floats.
    pub fn from_params(params: &[u8]) -> Option<Pose> {
        let v: Vec<f32> = (0..8).map(|i| f32_at(params, i)).collect::<Option<_>>()?;
        Some(Pose { x: v[0], y: v[1], z: v[2], r: v[3], joints: [v[4], v[5], v[6], v[7]] })
    }

    /// GetPose's 8 floats.
    pub fn to_params(&self) -> Vec<u8> {
        floats(&[
            self.x,
            self.y,
            self.z,
            self.r,
            self.joints[0],
            self.joints[1],
            self.joints[2],
            self.joints[3],
        ])
    }
}

/// Speeds and accelerations sent at start-up.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionParams {
    /// Joint velocity, deg/s (all four joints).
    pub joint_velocity: f32,
    /// Joint acceleration, deg/s².
    pub joint_acceleration: f32,
    /// Cartesian velocity, mm/s.
    pub xyz_velocity: f32,
    /// Cartesian acceleration, mm/s².
    pub xyz_acceleration: f32,
    /// Lift height of a JUMP, mm.
    pub jump_height: f32,
    /// Highest z a JUMP may rise to, mm.
    pub jump_z_limit: f32,
    /// Velocity ratio, percent.
    pub velocity_ratio: f32,
    /// Acceleration ratio, percent.
    pub acceleration_ratio: f32,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            joint_velocity: 200.0,
            joint_acceleration: 200.0,
            xyz_velocity: 200.0,
            xyz_acceleration: 200.0,
            jump_height: 30.0,
            jump_z_limit: 120.0,
            velocity_ratio: 100.0,
            acceleration_ratio: 100.0,
        }
    }
}

/// Little-endian bytes of `values`.
pub fn floats(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Request frames, one function per command.
pub mod request {
    use super::*;

    /// GetPose.
    pub fn get_pose() -> Packet {
        Packet::new(id::GET_POSE, Ctrl::GET, vec![])
    }
    /// GetAlarmsState.
    pub fn get_alarms() -> Packet {
        Packet::new(id::ALARMS, Ctrl::GET, vec![])
    }
    /// ClearAllAlarmsState (the vendor DLL's form: id 20 with the write bit).
    pub fn clear_alarms() -> Packet {
        Packet::new(id::ALARMS, Ctrl::SET, vec![])
    }
    /// SetHOMECmd, queued.
    pub fn home() -> Packet {
        Packet::new(id::HOME, Ctrl::SET_QUEUED, vec![0; 4])
    }
    /// SetEndEffectorSuctionCup, queued.
    pub fn suction(on: bool) -> Packet {
        Packet::new(id::SUCTION, Ctrl::SET_QUEUED, vec![1, u8::from(on)])
    }
    /// SetEndEffectorGripper, queued.
    pub fn gripper(grip: bool) -> Packet {
        Packet::new(id::GRIPPER, Ctrl::SET_QUEUED, vec![1, u8::from(grip)])
    }
    /// The four PTP parameter commands of start-up, immediate.
    pub fn motion_params(m: &MotionParams) -> [Packet; 4] {
        let jv = [m.joint_velocity; 4];
        let ja = [m.joint_acceleration; 4];
        [
            Packet::new(id::PTP_JOINT_PARAMS, Ctrl::SET, floats(&[jv, ja].concat())),
            Packet::new(
                id::PTP_COORDINATE_PARAMS,
                Ctrl::SET,
                floats(&[m.xyz_velocity, m.xyz_velocity, m.xyz_acceleration, m.xyz_acceleration]),
            ),
            Packet::new(id::PTP_JUMP_PARAMS, Ctrl::SET, floats(&[m.jump_height, m.jump_z_limit])),
            Packet::new(id::PTP_COMMON_PARAMS, Ctrl::SET, floats(&[m.velocity_ratio, m.acceleration_ratio])),
        ]
    }
    /// SetPTPCmd, queued.
    pub fn ptp(mode: PtpMode, x: f32, y: f32, z: f32, r: f32) -> Packet {
        let mut params = vec![mode as u8];
        params.extend(floats(&[x, y, z, r]));
        Packet::new(id::PTP, Ctrl::SET_QUEUED, params)
    }
    /// An immediate queue-control command (start, stop, force stop, clear).
    pub fn queue_control(command: u8) -> Packet {
        Packet::new(command, Ctrl::SET, vec![])
    }
    /// GetQueuedCmdCurrentIndex.
    pub fn current_index() -> Packet {
        Packet::new(id::QUEUE_CURRENT_INDEX, Ctrl::GET, vec![])
    }
    /// GetQueuedCmdLeftSpace.
    pub fn left_space() -> Packet {
        Packet::new(id::QUEUE_LEFT_SPACE, Ctrl::GET, vec![])
    }
}
