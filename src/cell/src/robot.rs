//! The arm behind one trait, and the Magician's pick motion.

use std::future::Future;
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite};

use dobot::{Effector, Magician, MotionParams, PtpMode, RobotError};

/// An arm that can pick at a point and place at another.
pub trait Robot: Send {
    /// Start-up: queue started and cleared, motion parameters, alarms
    /// checked, homed if asked.
    fn prepare(&mut self) -> impl Future<Output = Result<(), RobotError>> + Send;
    /// Picks at `pick` (x, y, z mm) and places at `place` (x, y, z, r), and
    /// waits until the arm is done.
    fn pick_and_place(
        &mut self,
        pick: [f64; 3],
        place: [f64; 4],
    ) -> impl Future<Output = Result<(), RobotError>> + Send;
    /// Drags the tool in a straight line from `from` to `to` (both x, y, z
    /// mm) to spread a pile the loop cannot pick from, then lifts away.
    fn sweep(&mut self, from: [f64; 3], to: [f64; 3]) -> impl Future<Output = Result<(), RobotError>> + Send;
    /// Stops all motion now.
    fn stop(&mut self) -> impl Future<Output = Result<(), RobotError>> + Send;
    /// Reads and clears alarms; returns the bits that were set.
    fn clear_alarms(&mut self) -> impl Future<Output = Result<Vec<u16>, RobotError>> + Send;
}

/// How the Magician picks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PickMotion {
    /// Suction cup or gripper.
    pub effector: Effector,
    /// Speeds, accelerations and jump height.
    pub motion: MotionParams,
    /// Home at start-up.
    pub home_on_start: bool,
    /// Longest a pick-and-place may take before it counts as stuck.
    pub motion_timeout: Duration,
}

/// A Magician doing JUMP picks.
#[derive(Debug)]
pub struct MagicianArm<T> {
    driver: Magician<T>,
    setup: PickMotion,
}

impl<T: AsyncRead + AsyncWrite + Unpin + Send> MagicianArm<T> {
    /// An arm over a connected driver.
    pub fn new(driver: Magician<T>, setup: PickMotion) -> Self {
        Self { driver, setup }
    }

    /// The driver, for link statistics and direct commands.
    pub fn driver(&mut self) -> &mut Magician<T> {
        &mut self.driver
    }
}

impl<T: AsyncRead + AsyncWrite + Unpin + Send> Robot for MagicianArm<T> {
    async fn prepare(&mut self) -> Result<(), RobotError> {
        let pose = self.driver.start_up(&self.setup.motion).await?;
        tracing::info!(?pose, "arm ready");
        if self.setup.home_on_start {
            self.driver.home(self.setup.motion_timeout).await?;
        }
        Ok(())
    }

    async fn pick_and_place(&mut self, pick: [f64; 3], place: [f64; 4]) -> Result<(), RobotError> {
        let [x, y, z] = pick.map(|v| v as f32);
        let effector = self.setup.effector;
        self.driver.ptp(PtpMode::JumpXyz, x, y, z, place[3] as f32).await?;
        self.driver.effector(effector, true).await?;
        let [px, py, pz, pr] = place.map(|v| v as f32);
        self.driver.ptp(PtpMode::JumpXyz, px, py, pz, pr).await?;
        let last = self.driver.effector(effector, false).await?;
        self.driver.wait_for(last, self.setup.motion_timeout).await
    }

    async fn sweep(&mut self, from: [f64; 3], to: [f64; 3]) -> Result<(), RobotError> {
        let [fx, fy, fz] = from.map(|v| v as f32);
        let [tx, ty, tz] = to.map(|v| v as f32);
        self.driver.ptp(PtpMode::JumpXyz, fx, fy, fz, 0.0).await?;
        self.driver.ptp(PtpMode::MovlXyz, tx, ty, tz, 0.0).await?;
        let lift = self.setup.motion.jump_height.max(10.0);
        let last = self.driver.ptp(PtpMode::MovlXyz, tx, ty, tz + lift, 0.0).await?;
        self.driver.wait_for(last, self.setup.motion_timeout).await
    }

    async fn stop(&mut self) -> Result<(), RobotError> {
        self.driver.emergency_stop().await
    }

    async fn clear_alarms(&mut self) -> Result<Vec<u16>, RobotError> {
        let alarms = self.driver.alarms().await?;
        if !alarms.is_empty() {
            self.driver.clear_alarms().await?;
            // The controller stopped its queue on the alarm: start afresh.
            self.driver.queue_control(dobot::protocol::id::QUEUE_CLEAR).await?;
            self.driver.queue_control(dobot::protocol::id::QUEUE_START).await?;
        }
        Ok(alarms)
    }
}
