//! A whole simulated cell: the bin, a camera on it, a simulated Magician
//! over an in-memory pipe that picks from it, and a calibration measured
//! from markers the way an integrator would (jogging to each, with reading
//! noise).

use std::sync::{Arc, Mutex};

use image::GrayImage;
use tokio::io::DuplexStream;

use crate::calibration::{Calibration, CalibrationError, MapKind};
use crate::camera::{Camera, CameraError};
use crate::pick::PickJudge;
use crate::robot::{MagicianArm, PickMotion};
use crate::simbin::{SimBin, SimBinConfig, SimSection, TABLE_Z_MM};
use dobot::simulated::{ArmCounters, Faults, SimArmConfig, SimulatedMagician, Workcell};
use dobot::{DriverTimeouts, Magician};

/// The simulated bin as a camera: renders the scene as it is now.
#[derive(Debug, Clone)]
pub struct SimCamera {
    bin: Arc<Mutex<SimBin>>,
}

impl SimCamera {
    /// A camera over the shared simulated bin.
    pub fn new(bin: Arc<Mutex<SimBin>>) -> Self {
        Self { bin }
    }

    /// The bin, locked for a capture.
    fn bin(&self) -> Result<std::sync::MutexGuard<'_, SimBin>, CameraError> {
        self.bin.lock().map_err(|_| CameraError::Device {
            source_name: "sim".into(),
            message: "the simulated bin's lock is poisoned".into(),
        })
    }
}

impl Camera for SimCamera {
    fn capture(&mut self) -> Result<GrayImage, CameraError> {
        Ok(self.bin()?.capture())
    }

    fn capture_stereo(&mut self) -> Result<(GrayImage, GrayImage), CameraError> {
        self.bin()?
            .capture_stereo()
            .ok_or_else(|| CameraError::NoRightEye("sim (the paper style's overhead camera)".into()))
    }

    fn describe(&self) -> String {
        "sim".into()
    }
}

/// Judges picks by the simulated bin's truth.
#[derive(Debug, Clone)]
pub struct SimJudge {
    bin: Arc<Mutex<SimBin>>,
}

impl SimJudge {
    /// A judge of `bin`.
    pub fn new(bin: Arc<Mutex<SimBin>>) -> Self {
        Self { bin }
    }
}

impl PickJudge for SimJudge {
    fn outcome(&mut self) -> Option<(bool, String)> {
        let outcome = self.bin.lock().ok()?.take_outcome()?;
        let detail = match outcome.distance_mm {
            Some(d) => format!("{} ({d:.1} mm from the grasp point)", outcome.reason),
            None => outcome.reason,
        };
        Some((outcome.success, detail))
    }

    fn cleared(&self) -> Option<(usize, usize)> {
        let bin = self.bin.lock().ok()?;
        Some((bin.moved(), bin.initial_nuts()))
    }
}

/// The parts of a simulated cell.
#[derive(Debug)]
pub struct SimCell {
    /// The bin, shared by camera, arm and judge.
    pub bin: Arc<Mutex<SimBin>>,
    /// The camera on it.
    pub camera: SimCamera,
    /// The arm, driven over the protocol.
    pub arm: MagicianArm<DuplexStream>,
    /// Fault switches of the simulated arm.
    pub faults: Arc<Faults>,
    /// Counters of the simulated arm.
    pub counters: Arc<ArmCounters>,
    /// The cell's calibration, fitted from 16 jogged markers.
    pub calibration: Calibration,
    /// Judge of picks.
    pub judge: SimJudge,
}

/// Lowest target z the simulated cell allows: 5 mm under the table top
/// (the cup's spring gives).
pub const SIM_Z_LIMITS_MM: [f64; 2] = [TABLE_Z_MM - 5.0, 120.0];

/// Builds a simulated cell; must run inside a Tokio runtime (the arm is a task).
pub fn build(
    bin: SimBinConfig,
    arm: SimArmConfig,
    motion: PickMotion,
    timeouts: DriverTimeouts,
) -> Result<SimCell, String> {
    let bin = Arc::new(Mutex::new(SimBin::new(bin)?));
    let world: Arc<Mutex<dyn Workcell>> = bin.clone();
    let magician = SimulatedMagician::new(arm, Some(world));
    let (faults, counters) = (magician.faults(), magician.counters());
    let (pipe, _task) = magician.spawn();
    let calibration = calibrate(&*bin.lock().map_err(|_| "bin lock poisoned".to_string())?)?;
    Ok(SimCell {
        camera: SimCamera::new(Arc::clone(&bin)),
        arm: MagicianArm::new(Magician::new(pipe, timeouts), motion),
        judge: SimJudge::new(Arc::clone(&bin)),
        bin,
        faults,
        counters,
        calibration,
    })
}

/// The calibration an integrator would measure on `bin`: 16 markers
/// jogged to (0.3 mm reading noise), the workspace the bin's floor.
pub fn calibrate(bin: &SimBin) -> Result<Calibration, String> {
    let size = [bin.scene().config.width as u32, bin.scene().config.height as u32];
    let pairs = bin.marker_pairs(4, 24.0, 0.3, 7);
    Calibration::fit(MapKind::Homography, &pairs, size, None, Some(bin.floor_polygon()), SIM_Z_LIMITS_MM)
        .map_err(|e: CalibrationError| e.to_string())
}

/// The exact stereo calibration of a simulated ZED 2i (the left eye's crop
/// of `size`, the right eye's frame wider by the rig's margin): what a
/// factory file would hold for the simulator's camera.
pub fn stereo_calibration(rig: &sim::stereo::StereoRig, size: [u32; 2]) -> crate::stereo::StereoCalibration {
    let eye = |p: &sim::camera::Pinhole| crate::stereo::Intrinsics {
        fy: p.fy,
        k1: p.k1,
        k2: p.k2,
        ..crate::stereo::Intrinsics::pinhole(p.fx, p.cx, p.cy)
    };
    crate::stereo::StereoCalibration {
        image_size: size,
        left: eye(&rig.left),
        right: eye(&rig.right),
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation_mm: [rig.baseline_mm, 0.0, 0.0],
        right_image_size: Some([size[0] + rig.right_margin_px as u32, size[1]]),
    }
}

/// The height gauge of a simulated bin's stereo camera with the `[stereo]`
/// settings `section`: its exact stereo calibration, and `calibration`'s
/// markers (in the crop `crop` of the left eye) for the plane heights are
/// measured from. `None` for the paper style's overhead camera.
pub fn height_gauge(
    bin: &SimBin,
    calibration: &Calibration,
    section: &crate::stereo::StereoSection,
    crop: Option<[u32; 4]>,
) -> Option<anyhow::Result<crate::stereo::HeightGauge>> {
    let eye = [bin.scene().config.width as u32, bin.scene().config.height as u32];
    let stereo = stereo_calibration(&bin.stereo_rig()?, eye);
    Some(section.gauge_from(&stereo, calibration, crop))
}

/// A simulated cell as its `[sim]` and `[stereo]` sections say, ready for
/// the loop.
#[derive(Debug)]
pub struct Configured {
    /// The camera on the bin.
    pub camera: SimCamera,
    /// The arm, driven over the protocol.
    pub arm: MagicianArm<DuplexStream>,
    /// The calibration file's, else the one fitted from 16 jogged markers.
    pub calibration: Calibration,
    /// Judge of picks, by the bin's truth.
    pub judge: SimJudge,
    /// Heights from its stereo camera, when `stereo.enabled`.
    pub heights: Option<crate::pick::Heights>,
}

/// The simulated cell of `sim` (the bin, the arm over a pipe at its
/// speed-up), calibrated from 16 jogged markers unless `calibration_file`
/// is given, with heights from its stereo camera when `stereo.enabled`
/// (its exact stereo calibration unless `stereo.calibration` names one).
/// Must run inside a Tokio runtime.
pub fn configured(
    sim: &SimSection,
    stereo: &crate::stereo::StereoSection,
    crop: Option<[u32; 4]>,
    motion: PickMotion,
    timeouts: DriverTimeouts,
    calibration_file: Option<Calibration>,
) -> anyhow::Result<Configured> {
    let arm = SimArmConfig { speedup: sim.speedup, ..SimArmConfig::default() };
    let cell =
        build(sim.bin.clone(), arm, motion, timeouts).map_err(|e| anyhow::anyhow!("simulated cell: {e}"))?;
    let r = &cell.calibration.residuals;
    tracing::info!(rms_mm = r.rms_mm, max_mm = r.max_mm, held_out_mm = ?r.held_out_max_mm, "simulated cell calibrated from 16 markers");
    let calibration = calibration_file.unwrap_or(cell.calibration);
    let heights = if stereo.enabled {
        let bin = cell.bin.lock().map_err(|_| anyhow::anyhow!("the simulated bin's lock is poisoned"))?;
        Some(sim_heights(&bin, stereo, crop, &calibration)?)
    } else {
        None
    };
    Ok(Configured { camera: cell.camera, arm: cell.arm, calibration, judge: cell.judge, heights })
}

/// A simulated cell's heights: from `stereo.calibration` when set, else
/// from its camera's exact stereo calibration.
fn sim_heights(
    bin: &SimBin,
    stereo: &crate::stereo::StereoSection,
    crop: Option<[u32; 4]>,
    calibration: &Calibration,
) -> anyhow::Result<crate::pick::Heights> {
    use anyhow::Context;
    let size = [bin.scene().config.width as u32, bin.scene().config.height as u32];
    let gauge = match &stereo.calibration {
        Some(_) => stereo.gauge(size, calibration, crop)?,
        None => height_gauge(bin, calibration, stereo, crop).context(
            "stereo.enabled needs two eyes: the paper style's overhead camera has one (set sim.bin.style to randomized or held_out)",
        )??,
    };
    Ok(crate::pick::Heights { gauge, policy: stereo.policy() })
}
