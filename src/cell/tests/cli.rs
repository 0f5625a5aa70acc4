//! The `latentpick-cell` binary: `calibrate` from a pairs file, and clear
//! errors for bad configuration.

use std::process::Command;

fn cell() -> Command {
    Command::new(env!("CARGO_BIN_EXE_latentpick-cell"))
}

#[test]
fn calibrate_fits_saves_and_reports_residuals_in_mm() {
    let dir = tempfile::tempdir().expect("tempdir");
    let pairs = dir.path().join("pairs.csv");
    // robot = (150 + 0.3 v, -95 + 0.3 u) plus a few tenths of a mm of reading noise.
    let mut csv = String::from("u,v,x,y\n");
    for (i, (u, v)) in
        [(20.0, 20.0), (620.0, 20.0), (620.0, 460.0), (20.0, 460.0), (320.0, 240.0), (100.0, 300.0)]
            .into_iter()
            .enumerate()
    {
        let noise = if i % 2 == 0 { 0.2 } else { -0.2 };
        csv.push_str(&format!("{u},{v},{},{}\n", 150.0 + 0.3 * v + noise, -95.0 + 0.3 * u - noise));
    }
    std::fs::write(&pairs, csv).expect("write");
    let out = dir.path().join("calibration.json");
    let run = cell()
        .args(["calibrate", "--pairs"])
        .arg(&pairs)
        .args(["--image-size", "640x480", "--z-min", "-60", "--out"])
        .arg(&out)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{stdout} {}", String::from_utf8_lossy(&run.stderr));
    assert!(stdout.contains("residual rms") && stdout.contains("held-out max"), "{stdout}");
    let c = cell::calibration::Calibration::load(&out).expect("saved");
    let [x, y] = c.pixel_to_robot([320.0, 240.0]);
    assert!((x - 222.0).abs() < 0.5 && (y - 1.0).abs() < 0.5, "({x}, {y})");
    assert_eq!(c.z_limits_mm, [-60.0, 120.0]);

    let few = dir.path().join("few.csv");
    std::fs::write(&few, "1,2,3,4\n5,6,7,8\n").expect("write");
    let run = cell()
        .args(["calibrate", "--pairs"])
        .arg(&few)
        .args(["--image-size", "640x480"])
        .output()
        .expect("runs");
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("at least 4 point pairs"));
}

#[test]
fn bad_configuration_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = dir.path().join("cell.toml");
    std::fs::write(&config, "[pick]\nmood = \"template\"\n").expect("write");
    let run = cell().arg("--config").arg(&config).output().expect("runs");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("mood"), "{stderr}");
    // The same flags before a subcommand are refused, not silently dropped
    // (`run` takes its own: `latentpick-cell run --config ...`).
    let run = cell().arg("--config").arg(&config).arg("run").output().expect("runs");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("cannot be used with"), "{stderr}");
    let run = cell().arg("run").arg("--config").arg(&config).output().expect("runs");
    assert!(String::from_utf8_lossy(&run.stderr).contains("mood"), "run reads its own --config");
    // A real arm without a calibration is refused before anything moves.
    std::fs::write(
        &config,
        "[camera]\nsource = \"replay:/nonexistent\"\n[robot]\nport = \"/dev/ttyUSB9\"\n[status]\n",
    )
    .expect("write");
    let run = cell().arg("--config").arg(&config).args(["--status-addr", "off"]).output().expect("runs");
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("needs a calibration"), "{stderr}");
}
