//! The words `eval picking` writes above its table: which loop ran, and
//! how each pick's Z was had.

use super::picking::PickingArgs;

/// The loop the trials ran: the paper's, or ours with what it adds.
pub(super) fn loop_kind(args: &PickingArgs) -> String {
    if args.paper_loop {
        "the paper's loop (no retry memory, no seal check, no sweeps, the paper's fixed threshold)"
            .to_string()
    } else {
        let seal = if args.fixed_seal {
            format!("a fixed seal floor of {}", args.min_seal_score)
        } else {
            format!("a seal floor calibrated from each trial's first frames with margin {}", args.seal_margin)
        };
        let threshold =
            if args.calibrates_threshold() { "a calibrated threshold" } else { "the mode's fixed threshold" };
        let stuck = if args.stuck_until_changed {
            "stuck spots freed only by a sweep that changed the pile there"
        } else {
            "stuck spots"
        };
        let mut edge = if args.past_edge_px > 0 {
            format!(", template windows reaching {} px past the frame's edges", args.past_edge_px)
        } else {
            String::new()
        };
        if args.sweeps_restart_on_pick {
            edge.push_str(", the sweep budget restarting at each successful pick");
        }
        if args.sweep_edge_inward {
            edge.push_str(", weak matches at the frame's or the workspace's edge swept inwards along it");
        }
        let share = args
            .wait_below_reference_share
            .unwrap_or(cell::pick::PickSettings::default().wait_below_reference_share);
        if share > 0.0 {
            edge.push_str(&format!(
                ", a candidate under {share} of the first frames' best match waiting for a sweep while one is left"
            ));
        }
        if args.min_seal_after_sweeps > 0.0 {
            edge.push_str(&format!(
                ", a seal floor of {} once the sweeps are spent",
                args.min_seal_after_sweeps
            ));
        }
        format!("our loop (retry memory, {stuck}, {seal}, {threshold} and pile sweeps on{edge})")
    }
}

/// How each pick's Z was had: the fixed table-plane Z, or the stereo
/// pair's height and the checks on it.
pub(super) fn heights(args: &PickingArgs) -> String {
    if args.stereo {
        let fallback = match args.stereo_fallback.unwrap_or_default() {
            cell::stereo::HeightFallback::FixedZ => "the fixed Z where no height is had",
            cell::stereo::HeightFallback::FixedZAfterSweeps => {
                "a candidate without a height passed over while sweeps are left, then picked at the fixed Z"
            }
            cell::stereo::HeightFallback::Skip => "a candidate without a height never picked",
        };
        let tilt = args.max_tilt_deg.unwrap_or(cell::stereo::settings::DEFAULT_MAX_TILT_DEG);
        let mut tilt = if tilt < 90.0 {
            format!("; a face measured tilted more than {tilt}° passed over while sweeps are left")
        } else {
            String::new()
        };
        let stereo = cell::stereo::StereoSection::default();
        let raised = args.min_raised_depth_score.unwrap_or(stereo.min_raised_depth_score);
        if raised > 0.0 {
            tilt.push_str(&format!(
                "; a candidate over {} mm up whose depth match scores under {raised} passed over while sweeps are left",
                stereo.raised_mm
            ));
        }
        let loose = args.loose_left_right_px.unwrap_or(cell::stereo::settings::DEFAULT_LOOSE_LEFT_RIGHT_PX);
        let loose = if loose > 0.0 {
            format!(
                ", or at its match's height where only the left-right check refused it, within {loose} px"
            )
        } else {
            String::new()
        };
        format!(
            "picking each nut at its height from the stereo pair (plausible from {} mm; {fallback}{loose}{tilt})",
            args.stereo_lowest_mm.unwrap_or(cell::stereo::HeightLimits::default().lowest_mm),
        )
    } else {
        "picking at the fixed table-plane Z".to_string()
    }
}
