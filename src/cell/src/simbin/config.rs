//! `[sim]` and `[sim.bin]`: the simulated arm's speed and how the simulated
//! bin is set up.

use serde::{Deserialize, Serialize};
use sim::look::Style;
use sim::scene::Preset;

/// How the simulated bin is set up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimBinConfig {
    /// The scene preset (`poses`, `overlap`, `lighting`, `coins`, `washers`,
    /// `stacked`).
    pub preset: String,
    /// How the camera sees it: `paper` (the presets' overhead camera, the
    /// default), `randomized` or `held_out` (a pinhole camera and a look
    /// drawn from the seed; see the `sim` crate's `look`).
    pub style: String,
    /// Seed of the scene and of grasp outcomes.
    pub seed: u64,
    /// Nuts in the bin.
    pub nuts: usize,
    /// Frame size.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// Largest distance from a nut's grasp point that still grasps it, mm.
    pub grasp_tolerance_mm: f64,
    /// Chance that a grasp on a graspable nut fails anyway.
    pub slip_probability: f64,
    /// How far the suction cup gives when pressed onto a part, mm: a pick
    /// aimed lower than the part's top by more fails and shoves the part.
    /// [`SPRING_TRAVEL_MM`] (the default) for a spring-loaded level
    /// compensator, [`BELLOWS_TRAVEL_MM`] for the Magician's stock cup.
    pub cup_travel_mm: f64,
}

/// Travel of a spring-loaded level compensator under the cup, mm (what the
/// simulated cell has always had).
pub const SPRING_TRAVEL_MM: f64 = 25.0;

/// Travel of the Magician's stock suction cup, a small bellows, mm (an
/// assumption: a few millimetres; we take 4).
pub const BELLOWS_TRAVEL_MM: f64 = 4.0;

impl Default for SimBinConfig {
    fn default() -> Self {
        Self {
            preset: String::new(),
            style: String::new(),
            seed: 1,
            nuts: 25,
            width: 640,
            height: 480,
            grasp_tolerance_mm: 4.0,
            slip_probability: 0.02,
            cup_travel_mm: SPRING_TRAVEL_MM,
        }
    }
}

impl SimBinConfig {
    /// The preset, `lighting` (nuts scattered, an extra coloured light) when unset.
    pub fn preset(&self) -> Result<Preset, String> {
        let name = if self.preset.is_empty() { "lighting" } else { self.preset.as_str() };
        Preset::from_name(name).ok_or_else(|| format!("unknown preset {name:?}"))
    }

    /// The style, `paper` when unset.
    pub fn style(&self) -> Result<Style, String> {
        let name = if self.style.is_empty() { "paper" } else { self.style.as_str() };
        Style::parse(name)
    }
}

/// `[sim]`: the simulated bin and arm (camera `sim`, robot port `sim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimSection {
    /// The simulated bin.
    pub bin: SimBinConfig,
    /// The simulated arm runs this many times faster than real; robot
    /// times are scaled back for picks per hour.
    pub speedup: f64,
}

impl Default for SimSection {
    fn default() -> Self {
        Self { bin: SimBinConfig::default(), speedup: 20.0 }
    }
}

impl SimSection {
    /// Checks values that parse but cannot work; the preset and style only
    /// when the cell is `simulated`.
    pub fn validate(&self, simulated: bool) -> anyhow::Result<()> {
        let travel = self.bin.cup_travel_mm;
        if !(travel.is_finite() && travel >= 0.0) {
            anyhow::bail!("sim.bin.cup_travel_mm {travel} must be 0 or more");
        }
        if self.speedup.is_nan() || self.speedup <= 0.0 {
            anyhow::bail!("sim.speedup must be positive");
        }
        if simulated {
            self.bin.preset().map_err(|e| anyhow::anyhow!("sim.bin.preset: {e}"))?;
            self.bin.style().map_err(|e| anyhow::anyhow!("sim.bin.style: {e}"))?;
        }
        Ok(())
    }
}
