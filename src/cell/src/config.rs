//! The cell's configuration: a TOML file (every key optional, unknown keys
//! refused) that command-line flags override. `deploy/cell.toml` is a
//! commented example.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::client::Backoff;
use crate::pick::{LoopConfig, Mode, PickSettings};
use dobot::{Effector, MotionParams};

/// The whole configuration.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellConfig {
    /// The server to ask.
    pub server: ServerSection,
    /// The camera.
    pub camera: CameraSection,
    /// The arm.
    pub robot: RobotSection,
    /// The calibration file.
    pub calibration: CalibrationSection,
    /// The loop.
    pub pick: PickSettings,
    /// The data engine's records.
    pub record: RecordSection,
    /// The cell's status endpoint.
    pub status: StatusSection,
    /// The simulated bin and arm (camera `sim`, robot port `sim`); only in
    /// a build with the simulator (feature `sim`).
    #[cfg(feature = "sim")]
    pub sim: crate::simbin::SimSection,
    /// How many trials to run.
    pub run: RunSection,
    /// Pick heights from the stereo pair.
    pub stereo: crate::stereo::StereoSection,
}

/// `[server]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerSection {
    /// Base URL.
    pub url: String,
    /// Bearer token (or set `LATENTPICK_API_KEY`).
    pub api_key: Option<String>,
    /// File holding the bearer token (or set `LATENTPICK_API_KEY_FILE`):
    /// a mounted secret.
    pub api_key_file: Option<PathBuf>,
    /// Per-request timeout, ms.
    pub timeout_ms: u64,
    /// First retry delay, ms.
    pub backoff_initial_ms: u64,
    /// Longest retry delay, ms.
    pub backoff_max_ms: u64,
    /// Longest wait for a server that is away before failing, s.
    pub patience_s: u64,
}

impl ServerSection {
    /// The bearer token: `api_key`, else `$LATENTPICK_API_KEY`, else the
    /// first line of `api_key_file` (or `$LATENTPICK_API_KEY_FILE`); `None`
    /// for an open server. A named file that cannot be read, or is empty, is
    /// an error rather than a silent anonymous cell.
    pub fn resolve_api_key(&self) -> anyhow::Result<Option<String>> {
        let env = |name: &str| std::env::var(name).ok().filter(|v| !v.trim().is_empty());
        if let Some(key) = self.api_key.clone().or_else(|| env("LATENTPICK_API_KEY")) {
            return Ok(Some(key.trim().to_string()));
        }
        let Some(file) =
            self.api_key_file.clone().or_else(|| env("LATENTPICK_API_KEY_FILE").map(PathBuf::from))
        else {
            return Ok(None);
        };
        let text = std::fs::read_to_string(&file)
            .map_err(|e| anyhow::anyhow!("server.api_key_file {}: {e}", file.display()))?;
        match text.lines().next().map(str::trim).filter(|k| !k.is_empty()) {
            Some(key) => Ok(Some(key.to_string())),
            None => Err(anyhow::anyhow!("server.api_key_file {}: empty", file.display())),
        }
    }
}

impl Default for ServerSection {
    fn default() -> Self {
        Self {
            url: "http://127.0.0.1:8080".into(),
            api_key: None,
            api_key_file: None,
            timeout_ms: 15_000,
            backoff_initial_ms: 100,
            backoff_max_ms: 5_000,
            patience_s: 300,
        }
    }
}

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSection {
    /// `sim`, `replay:<dir>` or `v4l2:<device>`.
    pub source: String,
    /// Requested capture width (V4L2).
    pub width: u32,
    /// Requested capture height (V4L2).
    pub height: u32,
    /// Keep the left half of side-by-side stereo frames (the ZED 2i).
    pub side_by_side: bool,
    /// Start a replay over at its end.
    pub repeat: bool,
    /// Workspace crop `[x, y, width, height]` of the frame.
    pub crop: Option<[u32; 4]>,
}

impl Default for CameraSection {
    fn default() -> Self {
        Self {
            source: DEFAULT_CAMERA.into(),
            width: 2560,
            height: 720,
            side_by_side: true,
            repeat: false,
            crop: None,
        }
    }
}

/// `[robot]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSection {
    /// `sim` or a serial device such as `/dev/ttyUSB0`.
    pub port: String,
    /// Baud rate.
    pub baud: u32,
    /// `suction` or `gripper`.
    pub effector: Effector,
    /// Home at start-up.
    pub home_on_start: bool,
    /// Pick height, robot z mm.
    pub pick_z_mm: f64,
    /// Place pose x, y, z, r.
    pub place: [f64; 4],
    /// Longest one pick-and-place may take, s.
    pub motion_timeout_s: u64,
    /// Reply timeout before a resend, ms (the vendor's 3000).
    pub reply_timeout_ms: u64,
    /// Attempts per command.
    pub attempts: u32,
    /// Speeds and accelerations.
    pub motion: MotionParams,
}

impl Default for RobotSection {
    fn default() -> Self {
        Self {
            port: DEFAULT_ROBOT_PORT.into(),
            baud: 115_200,
            effector: Effector::Suction,
            home_on_start: true,
            pick_z_mm: -50.0,
            place: [150.0, 200.0, 0.0, 0.0],
            motion_timeout_s: 60,
            reply_timeout_ms: 3000,
            attempts: 3,
            motion: MotionParams::default(),
        }
    }
}

/// `[calibration]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibrationSection {
    /// Calibration JSON from `latentpick-cell calibrate`; the simulated
    /// cell calibrates itself when unset.
    pub file: Option<PathBuf>,
}

impl LoopConfig {
    /// The loop's defaults for `mode`: what a default cell configuration
    /// gives ([`CellConfig::loop_config`], so the defaults live in one
    /// place), with robot time unscaled. They include our four additions to
    /// the paper's loop; [`LoopConfig::paper_loop`] removes them.
    pub fn new(mode: Mode) -> Self {
        let mut config = CellConfig::default();
        config.pick.mode = mode;
        Self { robot_time_scale: 1.0, ..config.loop_config() }
    }
}

/// `[run]`: how many trials the daemon runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    /// Trials back to back; 0 runs until stopped. A simulated cell gives
    /// trial `i` the bin seed `sim.bin.seed + i`, a fresh pile.
    pub trials: u32,
    /// Pause between trials, s (a real cell: time to refill the bin).
    pub pause_s: u64,
}

impl Default for RunSection {
    fn default() -> Self {
        Self { trials: 1, pause_s: 10 }
    }
}

/// `[record]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordSection {
    /// Where trials are recorded; nothing is recorded when unset.
    pub dir: Option<PathBuf>,
}

/// `[status]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StatusSection {
    /// Address of `/status` and `/metrics`, or `"off"` (as `--status-addr off`).
    #[serde(with = "status_addr")]
    pub addr: Option<SocketAddr>,
}

/// Parses a status address: `host:port` or `off`.
pub fn parse_status_addr(text: &str) -> Result<Option<SocketAddr>, String> {
    if text == "off" {
        return Ok(None);
    }
    text.parse().map(Some).map_err(|e| format!("status address {text:?}: {e} (use host:port, or off)"))
}

/// `[status] addr` as text: an address or `off`.
mod status_addr {
    use std::net::SocketAddr;

    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(addr: &Option<SocketAddr>, serializer: S) -> Result<S::Ok, S::Error> {
        match addr {
            Some(a) => serializer.collect_str(a),
            None => serializer.serialize_str("off"),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<SocketAddr>, D::Error> {
        super::parse_status_addr(&String::deserialize(deserializer)?).map_err(serde::de::Error::custom)
    }
}

impl Default for StatusSection {
    fn default() -> Self {
        Self { addr: Some(SocketAddr::from(([0, 0, 0, 0], 9090))) }
    }
}

/// `camera.source` by default: the simulated bin in a build with the
/// simulator, else the first V4L2 device.
pub const DEFAULT_CAMERA: &str = if cfg!(feature = "sim") { "sim" } else { "v4l2:/dev/video0" };

/// `robot.port` by default: the simulated arm in a build with the
/// simulator, else the Magician's usual USB serial device.
pub const DEFAULT_ROBOT_PORT: &str = if cfg!(feature = "sim") { "sim" } else { "/dev/ttyUSB0" };

/// Why a build without the simulator refuses `camera.source = "sim"`.
pub const NO_SIMULATOR: &str = "camera.source and robot.port \"sim\": this latentpick-cell was built without the simulator (cargo feature `sim`)";

impl CellConfig {
    /// Reads a TOML file.
    pub fn load(path: &Path) -> anyhow::Result<CellConfig> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("cannot read the config {}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| {
            let hint = if !cfg!(feature = "sim") && e.message().contains("unknown field `sim`") {
                "\n(the [sim] sections need a latentpick-cell built with the simulator, cargo feature `sim`)"
            } else {
                ""
            };
            anyhow::anyhow!("config {}: {e}{hint}", path.display())
        })
    }

    /// Parses TOML text.
    pub fn parse(text: &str) -> Result<CellConfig, toml::de::Error> {
        toml::from_str(text)
    }

    /// Whether the camera and the arm are the simulated ones.
    pub fn simulated(&self) -> bool {
        self.camera.source == "sim" && self.robot.port == "sim"
    }

    /// The loop settings this configuration gives.
    pub fn loop_config(&self) -> LoopConfig {
        LoopConfig {
            pick: self.pick.clone(),
            pick_z_mm: self.robot.pick_z_mm,
            place: self.robot.place,
            crop: self.camera.crop,
            backoff: Backoff {
                initial: Duration::from_millis(self.server.backoff_initial_ms.max(1)),
                max: Duration::from_millis(
                    self.server.backoff_max_ms.max(self.server.backoff_initial_ms.max(1)),
                ),
            },
            server_patience: Duration::from_secs(self.server.patience_s),
            camera_retries: 5,
            camera_retry_delay: Duration::from_millis(200),
            robot_time_scale: self.robot_time_scale(),
        }
    }

    /// How much faster than real the arm runs: the simulated arm's
    /// `sim.speedup`, else 1.
    fn robot_time_scale(&self) -> f64 {
        #[cfg(feature = "sim")]
        if self.simulated() {
            return self.sim.speedup.max(1e-3);
        }
        1.0
    }

    /// Checks values that parse but cannot work.
    pub fn validate(&self) -> anyhow::Result<()> {
        let bad = |m: String| Err(anyhow::anyhow!(m));
        if !(self.server.url.starts_with("http://") || self.server.url.starts_with("https://")) {
            return bad(format!("server.url {:?} must start with http:// or https://", self.server.url));
        }
        if let Some(t) = self.pick.threshold {
            if !(t.is_finite() && (-1.0..=1.0).contains(&t)) {
                return bad(format!("pick.threshold {t} must lie in -1..=1"));
            }
        }
        if let Some(r) = self.pick.threshold_reference {
            if !(r.is_finite() && r > 0.0 && r <= 1.0) {
                return bad(format!("pick.threshold_reference {r} must lie in 0 (exclusive) to 1"));
            }
        }
        let seal = self.pick.min_seal_score;
        if !(seal.is_finite() && (0.0..=1.0).contains(&seal)) {
            return bad(format!("pick.min_seal_score {seal} must lie in 0..=1 (0 turns the seal check off)"));
        }
        let after = self.pick.min_seal_after_sweeps;
        if !(after.is_finite() && (0.0..=1.0).contains(&after)) {
            return bad(format!(
                "pick.min_seal_after_sweeps {after} must lie in 0..=1 (0: no floor once sweeps are spent)"
            ));
        }
        let symmetry = self.pick.min_template_symmetry();
        if !(symmetry.is_finite() && (0.0..=1.0).contains(&symmetry)) {
            return bad(format!("pick.min_template_symmetry {symmetry} must lie in 0..=1 (0: off)"));
        }
        let share = self.pick.wait_below_reference_share;
        if !(share.is_finite() && (0.0..1.0).contains(&share)) {
            return bad(format!(
                "pick.wait_below_reference_share {share} must lie in 0..1 (a share of the reference score; 0: off)"
            ));
        }
        let confidence = self.pick.min_box_confidence;
        if !(confidence.is_finite() && (0.0..1.0).contains(&confidence)) {
            return bad(format!("pick.min_box_confidence {confidence} must lie in 0..1 (0: off)"));
        }
        if !self.robot.place.iter().chain([&self.robot.pick_z_mm]).all(|v| v.is_finite()) {
            return bad("robot.place and robot.pick_z_mm must be finite".into());
        }
        self.stereo.validate().map_err(|e| anyhow::anyhow!(e))?;
        if self.stereo.enabled && !self.simulated() && !self.camera.side_by_side {
            return bad("stereo.enabled needs both eyes: set camera.side_by_side = true (the ZED 2i's side-by-side frames)".into());
        }
        let sources = ["sim", "replay:", "v4l2:"];
        if !sources
            .iter()
            .any(|s| self.camera.source == *s || (s.ends_with(':') && self.camera.source.starts_with(s)))
        {
            return bad(format!(
                "camera.source {:?}: use sim, replay:<dir> or v4l2:<device>",
                self.camera.source
            ));
        }
        if (self.camera.source == "sim") != (self.robot.port == "sim") {
            return bad("the simulated camera and the simulated arm go together: set both camera.source and robot.port to \"sim\", or neither".into());
        }
        #[cfg(feature = "sim")]
        self.sim.validate(self.simulated())?;
        #[cfg(not(feature = "sim"))]
        if self.simulated() {
            return bad(NO_SIMULATOR.into());
        }
        if !(self.pick.seal_margin.is_finite() && self.pick.seal_margin >= 0.0) {
            return bad(format!("pick.seal_margin {} must be 0 or more", self.pick.seal_margin));
        }
        if let Some(ppm) = self.pick.pixels_per_mm {
            if !(ppm.is_finite() && ppm > 0.0) {
                return bad(format!("pick.pixels_per_mm {ppm} must be positive"));
            }
        }
        for (name, px) in [
            ("past_edge_px", self.pick.past_edge_px),
            ("past_edge_px_after_sweeps", self.pick.past_edge_px_after_sweeps),
        ] {
            if px > api::MAX_PAST_EDGE_PX {
                return bad(format!(
                    "pick.{name} {px} must be 0..={} (half a template)",
                    api::MAX_PAST_EDGE_PX
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_example_config_parses_and_validates() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/cell.toml");
        let c = CellConfig::load(&path).expect("example parses");
        c.validate().expect("example is valid");
        assert_eq!(c.pick.mode, Mode::Template);
        // The example states the defaults: a reader copying it gets what a
        // cell without it gets (its stereo calibration path aside).
        assert_eq!(c.pick, crate::pick::config::PickSettings::default());
        let stereo = crate::stereo::settings::StereoSection { calibration: None, ..c.stereo };
        assert_eq!(stereo, crate::stereo::settings::StereoSection::default());
    }

    #[test]
    fn stereo_settings_are_checked() {
        let c = CellConfig::parse("[stereo]\nenabled = true\nfallback = \"skip\"\n").expect("parses");
        assert_eq!(c.stereo.fallback, crate::stereo::HeightFallback::Skip);
        c.validate().expect("a simulated cell has its own stereo calibration");
        assert!(CellConfig::parse("[stereo]\nfallback = \"guess\"\n").is_err());
        let upside_down = CellConfig::parse("[stereo]\nlowest_mm = 50.0\n").expect("parses");
        let e = upside_down.validate().expect_err("lowest above highest").to_string();
        assert!(e.contains("stereo.lowest_mm"), "{e}");
        let one_eye = CellConfig::parse(
            "[camera]\nsource = \"v4l2:/dev/video0\"\nside_by_side = false\n[robot]\nport = \"/dev/ttyUSB0\"\n[stereo]\nenabled = true\n",
        )
        .expect("parses");
        let e = one_eye.validate().expect_err("one eye").to_string();
        assert!(e.contains("camera.side_by_side"), "{e}");
    }

    #[test]
    fn defaults_are_the_papers_and_unknown_keys_are_refused() {
        let c = CellConfig::parse("").expect("empty is all defaults");
        assert_eq!(c.loop_config().threshold(), 0.68);
        assert_eq!(c.loop_config().halt_after(), 5);
        let h = CellConfig::parse("[pick]\nmode = \"hybrid\"\n").expect("hybrid");
        assert_eq!(h.loop_config().threshold(), 0.5);
        let e = CellConfig::parse("[pick]\nmodee = \"hybrid\"\n").expect_err("typo");
        assert!(e.to_string().contains("modee"), "{e}");
        assert!(CellConfig::parse("[pick]\nmode = \"both\"\n").is_err());
    }

    /// `LoopConfig::new` is the default configuration's loop, and both
    /// `paper_loop`s turn off the same five additions.
    #[test]
    fn loop_defaults_come_from_the_configuration_and_the_paper_loop_drops_six_additions() {
        for mode in [Mode::Template, Mode::Hybrid] {
            let mut c = CellConfig::default();
            c.pick.mode = mode;
            let ours = LoopConfig::new(mode);
            assert_eq!(ours, LoopConfig { robot_time_scale: 1.0, ..c.loop_config() });
            assert_eq!(ours.threshold(), mode.default_threshold());
            let p = &ours.pick;
            assert!(p.max_sweeps > 0 && p.stuck_after > 0 && p.avoid_repeat_frames > 0);
            assert!(p.min_seal_score > 0.0);
            let paper = ours.clone().paper_loop();
            let q = &paper.pick;
            assert_eq!((q.avoid_repeat_frames, q.stuck_after, q.max_sweeps), (0, 0, 0));
            assert_eq!(q.min_seal_score, 0.0);
            assert_eq!(paper.seal_mode(), crate::seal::SealFloor::Off);
            assert_eq!(q.min_template_symmetry(), 0.0);
            assert_eq!(p.min_template_symmetry(), mode.default_min_template_symmetry());
            assert!(matches!(ours.seal_mode(), crate::seal::SealFloor::Calibrated { .. }));
            let tuned = mode.default_threshold();
            assert_eq!(paper.threshold_mode(), crate::threshold::MatchThreshold::Fixed(tuned));
            let calibrated = crate::threshold::MatchThreshold::Calibrated {
                tuned,
                tuned_reference: mode.default_reference(),
            };
            let by_default = if mode == Mode::Hybrid {
                calibrated
            } else {
                crate::threshold::MatchThreshold::Fixed(tuned)
            };
            assert_eq!(ours.threshold_mode(), by_default, "{mode:?}");
            let mut on = ours.clone();
            on.pick.calibrate_threshold = Some(true);
            assert_eq!(on.threshold_mode(), calibrated);
            // Nothing else changes.
            let restored = LoopConfig {
                pick: PickSettings {
                    avoid_repeat_frames: p.avoid_repeat_frames,
                    stuck_after: p.stuck_after,
                    stuck_until_changed: p.stuck_until_changed,
                    stir_unmoved: p.stir_unmoved,
                    halt_after_failures: p.halt_after_failures,
                    min_box_confidence: p.min_box_confidence,
                    max_sweeps: p.max_sweeps,
                    min_seal_score: p.min_seal_score,
                    calibrate_seal: p.calibrate_seal,
                    calibrate_threshold: p.calibrate_threshold,
                    sweep_aims_from_search: p.sweep_aims_from_search,
                    past_edge_px_after_sweeps: p.past_edge_px_after_sweeps,
                    min_template_symmetry: p.min_template_symmetry,
                    ..paper.pick.clone()
                },
                ..paper.clone()
            };
            assert_eq!(restored, ours);
            c.pick.paper_loop();
            assert_eq!(LoopConfig { robot_time_scale: 1.0, ..c.loop_config() }, paper);
        }
    }

    #[test]
    fn validation_catches_what_parses_but_cannot_work() {
        let mut c = CellConfig::default();
        c.validate().expect("defaults are valid");
        c.server.url = "localhost:8080".into();
        assert!(c.validate().is_err());
        let mut c = CellConfig::default();
        c.camera.source = "replay:/tmp/x".into();
        assert!(c.validate().is_err(), "a replay camera with the simulated arm");
        c.robot.port = "/dev/ttyUSB0".into();
        c.validate().expect("replay with a real port");
        c.pick.threshold = Some(f32::NAN);
        assert!(c.validate().is_err());
        c.pick.threshold = None;
        for bad in [0.0, 1.5, f32::NAN] {
            c.pick.threshold_reference = Some(bad);
            assert!(c.validate().is_err(), "threshold_reference {bad}");
        }
        let mut c = CellConfig::default();
        for bad in [-0.1, 1.5, f32::NAN] {
            c.pick.min_seal_score = bad;
            assert!(c.validate().is_err(), "min_seal_score {bad}");
        }
        c.pick.min_seal_score = 0.0;
        c.validate().expect("0 turns the seal check off");
        for bad in [-0.1, 1.5, f32::NAN] {
            c.pick.min_seal_after_sweeps = bad;
            assert!(c.validate().is_err(), "min_seal_after_sweeps {bad}");
        }
        c.pick.min_seal_after_sweeps = 0.5;
        c.validate().expect("0.5 is a floor");
        for bad in [-0.1, 1.5, f32::NAN] {
            c.pick.min_template_symmetry = Some(bad);
            assert!(c.validate().is_err(), "min_template_symmetry {bad}");
        }
        c.pick.min_template_symmetry = Some(0.0);
        c.validate().expect("0 turns the check off");
        for bad in [-0.1, 1.0, f32::NAN] {
            c.pick.wait_below_reference_share = bad;
            assert!(c.validate().is_err(), "wait_below_reference_share {bad}");
        }
        c.pick.wait_below_reference_share = 0.8;
        c.validate().expect("0.8 is a share");
        for bad in [-0.1, 1.0, f32::NAN] {
            c.pick.min_box_confidence = bad;
            assert!(c.validate().is_err(), "min_box_confidence {bad}");
        }
        c.pick.min_box_confidence = 0.0;
        c.validate().expect("0 turns the confidence floor off");
    }

    #[test]
    fn template_windows_stay_inside_the_frame_unless_told_and_reach_at_most_half_a_template() {
        let default = CellConfig::parse("").expect("defaults");
        assert_eq!(default.pick.past_edge_px, 0);
        assert_eq!(default.pick.past_edge_px_after_sweeps, 24, "once no sweep is left, past the edges");
        let told = CellConfig::parse("[pick]\npast_edge_px = 24\n").expect("told");
        assert_eq!(told.pick.past_edge_px, 24);
        told.validate().expect("24 is valid");
        let mut paper = told.pick.clone();
        paper.paper_loop();
        assert_eq!(paper.past_edge_px, 0, "the paper's loop scores windows inside the frame only");
        for key in ["past_edge_px", "past_edge_px_after_sweeps"] {
            let too_far = CellConfig::parse(&format!("[pick]\n{key} = 33\n")).expect("parses");
            let e = too_far.validate().expect_err("over half a template").to_string();
            assert!(e.contains(&format!("pick.{key} 33")), "{e}");
        }
        let after = CellConfig::parse("[pick]\npast_edge_px_after_sweeps = 16\n").expect("told");
        assert_eq!(after.pick.past_edge_px_after_sweeps, 16);
        let mut paper = after.pick.clone();
        paper.paper_loop();
        assert_eq!(paper.past_edge_px_after_sweeps, 0, "not after sweeps either");
    }

    #[test]
    fn strategies_are_parsed_with_the_file_and_a_bad_one_says_what_is_accepted() {
        let c = CellConfig::parse(
            "[pick]\nupdate_strategy = \"linear:150\"\nrefine_strategy = \"reconstruction\"\n",
        )
        .expect("valid strategies");
        assert_eq!(c.pick.update_strategy, api::UpdateStrategyName::Linear(150));
        assert_eq!(c.pick.refine_strategy, api::RefineStrategyName::Reconstruction);
        let e =
            CellConfig::parse("[pick]\nrefine_strategy = \"linear:150\"\n").expect_err("no linear refine");
        assert!(e.to_string().contains("refine_strategy") && e.to_string().contains("cem_warm"), "{e}");
        let e = CellConfig::parse("[pick]\nupdate_strategy = \"linear:0\"\n").expect_err("linear:0");
        assert!(e.to_string().contains("update_strategy") && e.to_string().contains("linear:N"), "{e}");
        let c = CellConfig::parse("[pick]\nbox_order = \"match_times_confidence\"\n").expect("an order");
        assert_eq!(c.pick.box_order, crate::pick::BoxOrder::MatchTimesConfidence);
        let e = CellConfig::parse("[pick]\nbox_order = \"confidence\"\n").expect_err("not an order");
        assert!(e.to_string().contains("box_order"), "{e}");
    }

    #[test]
    fn the_status_address_may_be_off_in_the_file_as_on_the_command_line() {
        let c = CellConfig::parse("[status]\naddr = \"off\"\n").expect("off");
        assert_eq!(c.status.addr, None);
        let c = CellConfig::parse("[status]\naddr = \"127.0.0.1:9191\"\n").expect("an address");
        assert_eq!(c.status.addr, Some(SocketAddr::from(([127, 0, 0, 1], 9191))));
        assert_eq!(CellConfig::parse("").expect("defaults").status.addr, StatusSection::default().addr);
        let e = CellConfig::parse("[status]\naddr = \"nine\"\n").expect_err("not an address");
        assert!(e.to_string().contains("off"), "the error names the accepted forms: {e}");
        let text =
            toml::to_string(&CellConfig::parse("[status]\naddr = \"off\"\n").expect("off")).expect("toml");
        assert_eq!(
            CellConfig::parse(&text).expect("round trip").status.addr,
            None,
            "off survives a round trip"
        );
    }

    #[test]
    fn the_api_key_comes_from_the_config_or_a_secret_file() {
        // (Assumes LATENTPICK_API_KEY{,_FILE} are unset, as in CI.)
        let dir = tempfile::tempdir().expect("tempdir");
        let file = dir.path().join("key");
        let mut s = ServerSection { api_key_file: Some(file.clone()), ..ServerSection::default() };
        let e = s.resolve_api_key().expect_err("an error").to_string();
        assert!(e.contains("api_key_file"), "a missing secret is an error, not an open cell: {e}");
        std::fs::write(&file, "\n").expect("write");
        assert!(s.resolve_api_key().expect_err("an error").to_string().contains("empty"));
        std::fs::write(&file, "  tok-a  \nignored\n").expect("write");
        assert_eq!(s.resolve_api_key().expect("a key").as_deref(), Some("tok-a"));
        s.api_key = Some("inline".into());
        assert_eq!(s.resolve_api_key().expect("a key").as_deref(), Some("inline"), "the inline key wins");
        assert_eq!(ServerSection::default().resolve_api_key().expect("a key"), None);
    }
}
