//! `latentpick eval picking`'s `[stereo]` flags: each, when given, sets
//! the cell's setting of the same name for every trial.

use clap::Args;

/// The `--stereo` trials' settings of the cell's `[stereo]` section;
/// unset ones keep the cell's defaults.
#[derive(Debug, Clone, Args)]
pub struct StereoFlags {
    /// With `--stereo`: the lowest plausible height above the markers'
    /// plane, mm (`stereo.lowest_mm`; unset: the cell's default).
    #[arg(long, allow_negative_numbers = true)]
    pub stereo_lowest_mm: Option<f64>,
    /// With `--stereo`: the steepest measured face tilt picked while sweeps
    /// are left, degrees (`stereo.max_tilt_deg`; 90: no tilt check; unset:
    /// the cell's default).
    #[arg(long)]
    pub max_tilt_deg: Option<f64>,
    /// With `--stereo`: what a candidate without a height gets
    /// (`stereo.fallback`: fixed_z, fixed_z_after_sweeps, skip; unset: the
    /// cell's default, fixed_z_after_sweeps; fixed_z for the rows run
    /// before 2026-12-22).
    #[arg(long, value_parser = parse_fallback)]
    pub stereo_fallback: Option<cell::stereo::HeightFallback>,
    /// With `--stereo`: a fallback whose match only failed the strict
    /// left-right check, within this many pixels, is picked at that
    /// match's height (`stereo.loose_left_right_px`; 0: off; unset: the
    /// cell's default).
    #[arg(long)]
    pub loose_left_right_px: Option<f64>,
    /// With `--stereo`: a candidate over 3 mm up whose depth match scores under this is passed
    /// over while sweeps are left (`stereo.min_raised_depth_score`; 0: off, as in
    /// `defaults_2026-12-22/` and every older row; unset: the cell's default, 0.7).
    #[arg(long)]
    pub min_raised_depth_score: Option<f32>,
    /// With `--stereo`: a stir goes through the highest point of the
    /// workspace the pair measures raised (`stereo.stir_at_raised`; unset:
    /// the cell's default, on since 2026-12-24; `false` for the rows run before).
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, default_missing_value = "true")]
    pub stir_at_raised: Option<bool>,
    /// With `--stereo`: a candidate whose depth match lies at the floor
    /// (the farthest depth searched) is never picked, not even at the
    /// fixed Z once sweeps are spent (`stereo.pass_over_floor`; unset: the
    /// cell's default).
    #[arg(long, action = clap::ArgAction::Set, num_args = 0..=1, default_missing_value = "true")]
    pub pass_over_floor: Option<bool>,
    /// With `--stereo`: candidates scoring within this much of the best
    /// are taken highest first (`stereo.prefer_top_within`; 0: by score
    /// only; unset: the cell's default).
    #[arg(long)]
    pub prefer_top_within: Option<f32>,
    /// With `--stereo`: the least share of a grasp ring that must lie in
    /// the frame for a height (the matcher's default unless set).
    #[arg(long)]
    pub min_ring_in_view: Option<f64>,
    /// With `--stereo`: the depth match's ring.
    #[command(flatten)]
    pub ring: super::RingArgs,
}

impl StereoFlags {
    /// Sets the flags given on the cell's `[stereo]` section.
    pub fn apply(&self, stereo: &mut cell::stereo::StereoSection) {
        stereo.lowest_mm = self.stereo_lowest_mm.unwrap_or(stereo.lowest_mm);
        stereo.max_tilt_deg = self.max_tilt_deg.unwrap_or(stereo.max_tilt_deg);
        stereo.fallback = self.stereo_fallback.unwrap_or(stereo.fallback);
        stereo.loose_left_right_px = self.loose_left_right_px.unwrap_or(stereo.loose_left_right_px);
        stereo.prefer_top_within = self.prefer_top_within.unwrap_or(stereo.prefer_top_within);
        stereo.min_ring_in_view = self.min_ring_in_view.unwrap_or(stereo.min_ring_in_view);
        self.ring.apply(stereo);
        stereo.min_raised_depth_score = self.min_raised_depth_score.unwrap_or(stereo.min_raised_depth_score);
        stereo.stir_at_raised = self.stir_at_raised.unwrap_or(stereo.stir_at_raised);
        stereo.pass_over_floor = self.pass_over_floor.unwrap_or(stereo.pass_over_floor);
    }
}

fn parse_fallback(name: &str) -> Result<cell::stereo::HeightFallback, String> {
    serde_json::from_value(serde_json::Value::String(name.into()))
        .map_err(|_| format!("{name:?}: one of fixed_z, fixed_z_after_sweeps, skip"))
}
