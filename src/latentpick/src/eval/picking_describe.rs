//! The words `eval picking` writes above its table: which loop ran, and
//! how each pick's Z was had, read off the settings the trials ran with
//! (so a default changed in the cell is described as it runs).

use cell::config::CellConfig;

/// The loop the trials ran: the paper's, or ours with what it adds.
pub(super) fn loop_kind(paper_loop: bool, config: &CellConfig) -> String {
    if paper_loop {
        return "the paper's loop (no retry memory, no seal check, no sweeps, the paper's fixed threshold)"
            .to_string();
    }
    let pick = &config.pick;
    let seal = if pick.calibrate_seal {
        format!("a seal floor calibrated from each trial's first frames with margin {}", pick.seal_margin)
    } else {
        format!("a fixed seal floor of {}", pick.min_seal_score)
    };
    let threshold =
        if pick.calibrates_threshold() { "a calibrated threshold" } else { "the mode's fixed threshold" };
    let stuck = if pick.stuck_until_changed {
        "stuck spots freed only by a sweep that changed the pile there"
    } else {
        "stuck spots"
    };
    let mut edge = if pick.past_edge_px > 0 {
        format!(", template windows reaching {} px past the frame's edges", pick.past_edge_px)
    } else {
        String::new()
    };
    if pick.past_edge_px_after_sweeps > pick.past_edge_px {
        edge.push_str(&format!(
            ", template windows reaching {} px past the frame's edges once no sweep is left",
            pick.past_edge_px_after_sweeps
        ));
    }
    if pick.mode == cell::pick::Mode::Hybrid && pick.min_box_confidence > 0.0 {
        edge.push_str(&format!(
            ", boxes under YOLO confidence {} waiting for a sweep while one is left",
            pick.min_box_confidence
        ));
    }
    if pick.stir_unmoved {
        edge.push_str(", sweep aims a sweep left unmoved passed over (a frame with only such aims stirred)");
    }
    if pick.search_after_passed_over && pick.mode == cell::pick::Mode::Template {
        edge.push_str(
            ", a new template searched for after a frame whose passing matches were all passed over",
        );
    }
    if pick.sweeps_restart_on_pick {
        edge.push_str(", the sweep budget restarting at each successful pick");
    }
    if pick.sweep_edge_inward {
        edge.push_str(", weak matches at the frame's or the workspace's edge swept inwards along it");
    }
    let share = pick.wait_below_reference_share;
    if share > 0.0 {
        edge.push_str(&format!(
            ", a candidate under {share} of the first frames' best match waiting for a sweep while one is left"
        ));
    }
    if pick.sweep_aims_from_search && pick.mode == cell::pick::config::Mode::Hybrid {
        edge.push_str(", sweeps aimed by a template search when boxes pass but none is picked");
        let after = pick.sweep_aims_from_search_after;
        if after > 0 {
            edge.push_str(&format!(" (after {after} sweeps since the last pick)"));
        }
    }
    if pick.box_order == cell::pick::BoxOrder::MatchTimesConfidence
        && pick.mode == cell::pick::config::Mode::Hybrid
    {
        edge.push_str(", boxes tried by match × YOLO confidence, best first");
    }
    if pick.halt_after_failures > 0 {
        edge.push_str(&format!(
            ", a trial ended after {} failed attempts in a row with no sweep left",
            pick.halt_after_failures
        ));
    }
    if pick.min_seal_after_sweeps > 0.0 {
        edge.push_str(&format!(", a seal floor of {} once the sweeps are spent", pick.min_seal_after_sweeps));
    }
    if pick.min_template_symmetry() > 0.0 {
        edge.push_str(&format!(
            ", templates under symmetry {} not picked with",
            pick.min_template_symmetry()
        ));
    }
    format!("our loop (retry memory, {stuck}, {seal}, {threshold} and pile sweeps on{edge})")
}

/// How each pick's Z was had: the fixed table-plane Z, or the stereo
/// pair's height and the checks on it.
pub(super) fn heights(config: &CellConfig) -> String {
    let stereo = &config.stereo;
    if !stereo.enabled {
        return "picking at the fixed table-plane Z".to_string();
    }
    let fallback = match stereo.fallback {
        cell::stereo::HeightFallback::FixedZ => "the fixed Z where no height is had",
        cell::stereo::HeightFallback::FixedZAfterSweeps => {
            "a candidate without a height passed over while sweeps are left, then picked at the fixed Z"
        }
        cell::stereo::HeightFallback::Skip => "a candidate without a height never picked",
    };
    let mut tilt = if stereo.max_tilt_deg < 90.0 {
        format!(
            "; a face measured tilted more than {}° passed over while sweeps are left",
            stereo.max_tilt_deg
        )
    } else {
        String::new()
    };
    let raised = stereo.min_raised_depth_score;
    if raised > 0.0 {
        tilt.push_str(&format!(
            "; a candidate over {} mm up whose depth match scores under {raised} passed over while sweeps are left",
            stereo.raised_mm
        ));
    }
    if stereo.stir_at_raised && config.pick.stir_unmoved {
        tilt.push_str(&format!("; stirs through the highest point measured over {} mm up", stereo.raised_mm));
    }
    let loose = if stereo.loose_left_right_px > 0.0 {
        format!(
            ", or at its match's height where only the left-right check refused it, within {} px",
            stereo.loose_left_right_px
        )
    } else {
        String::new()
    };
    let shipped = cell::stereo::StereoSection::default();
    if (stereo.ring_outer_mm, stereo.min_uniqueness) != (shipped.ring_outer_mm, shipped.min_uniqueness) {
        tilt.push_str(&format!(
            "; a grasp ring of {} mm outer radius matched with a uniqueness margin of {}",
            stereo.ring_outer_mm, stereo.min_uniqueness
        ));
    }
    if stereo.prefer_top_within != shipped.prefer_top_within {
        tilt.push_str(&match stereo.prefer_top_within {
            0.0 => "; candidates taken by score only, not highest first".to_string(),
            within => format!("; candidates within {within} of the best score taken highest first"),
        });
    }
    if stereo.pass_over_floor {
        tilt.push_str("; a candidate whose depth match lies at the floor never picked");
    }
    if stereo.retry_ring_outer_mm > 0.0 {
        tilt.push_str(&format!(
            "; where the grasp ring gives no depth, a {} mm ring with a uniqueness margin of {}",
            stereo.retry_ring_outer_mm, stereo.retry_min_uniqueness
        ));
    }
    format!(
        "picking each nut at its height from the stereo pair (plausible from {} mm; {fallback}{loose}{tilt})",
        stereo.lowest_mm,
    )
}
