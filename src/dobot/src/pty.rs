//! The simulated Magician on a pseudo-terminal: a real tty device that the
//! driver opens with `cell::daemon::open_serial`, as it opens the arm's
//! USB serial port, and that any other Dobot client (pydobotplus, DobotStudio
//! under Wine, a serial terminal) can open too.

use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use tokio::task::JoinHandle;
use tokio_serial::SerialPort;

use super::simulated::SimulatedMagician;

/// A simulated arm served on a pseudo-terminal.
#[derive(Debug)]
pub struct PtyArm {
    /// The device to open (`/dev/pts/N`).
    pub device: PathBuf,
    /// The task answering frames; it ends when the arm hangs up
    /// ([`super::simulated::Faults::hang_up`]) or the task is aborted.
    pub task: JoinHandle<()>,
}

fn serial_error(e: tokio_serial::Error) -> std::io::Error {
    std::io::Error::other(format!("cannot open a pseudo-terminal: {e}"))
}

/// Serves `arm` on a new pseudo-terminal (the master side; the driver opens
/// the slave device). Needs a Tokio runtime.
pub fn serve_on_pty(arm: SimulatedMagician) -> std::io::Result<PtyArm> {
    let (master, slave) = tokio_serial::SerialStream::pair().map_err(serial_error)?;
    let device = slave
        .name()
        .map(PathBuf::from)
        .ok_or_else(|| std::io::Error::other("the pseudo-terminal has no device name"))?;
    // The pair's slave holds an exclusive lock that would keep the driver
    // out: close it, and hold the device open with a plain descriptor
    // instead, so that the master's reads wait (rather than fail with EIO)
    // while no driver has the device open.
    drop(slave);
    let held =
        std::fs::OpenOptions::new().read(true).write(true).custom_flags(libc::O_NOCTTY).open(&device)?;
    let task = tokio::spawn(async move {
        let _held = held;
        if let Err(e) = arm.serve(master).await {
            tracing::debug!("simulated arm on the pty stopped: {e}");
        }
    });
    Ok(PtyArm { device, task })
}

/// Points `link` at `device` (replacing a link left by an earlier run, but
/// never a file that is not a link), so clients find the arm at a fixed path.
pub fn link_device(device: &Path, link: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(link) {
        Ok(meta) if meta.file_type().is_symlink() => std::fs::remove_file(link)?,
        Ok(_) => {
            return Err(std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                format!("{} exists and is not a link: choose another --pty path", link.display()),
            ))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    std::os::unix::fs::symlink(device, link)
}

/// A [`super::simulated::Workcell`] that appends each grasp, release and
/// queue stop to a JSON-lines file (`{"event": "grasp", "at": [x, y, z]}`,
/// robot mm; a stop also gives the commands it left `pending`), one
/// flushed line each, so a test outside the process can compare the arm's
/// targets with what the cell meant to send.
#[derive(Debug)]
pub struct EffectorLog {
    file: std::fs::File,
}

impl EffectorLog {
    /// Creates (or truncates) the log at `path`.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Ok(Self { file: std::fs::File::create(path)? })
    }

    fn write(&mut self, event: &str, at: [f32; 3]) {
        self.write_line(serde_json::json!({ "event": event, "at": at }));
    }

    fn write_line(&mut self, line: serde_json::Value) {
        use std::io::Write as _;
        if let Err(e) = writeln!(self.file, "{line}").and_then(|()| self.file.flush()) {
            tracing::error!("cannot write the effector log: {e}");
        }
    }
}

impl super::simulated::Workcell for EffectorLog {
    fn grasp(&mut self, at: [f32; 3]) {
        self.write("grasp", at);
    }
    fn release(&mut self, at: [f32; 3]) {
        self.write("release", at);
    }
    fn stopped(&mut self, at: [f32; 3], pending: usize) {
        self.write_line(serde_json::json!({ "event": "stop", "at": at, "pending": pending }));
    }
}
