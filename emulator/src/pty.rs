//! A pseudo-terminal pair in raw mode and the symlink that names its slave.

use std::ffi::CStr;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};

/// An open pseudo-terminal: the master (our side, non-blocking) and the slave, which we hold
/// open too so the master never sees a hang-up while the driver reopens.
pub struct Pty {
    master: OwnedFd,
    slave: OwnedFd,
    slave_path: PathBuf,
}

fn check(rc: libc::c_int) -> io::Result<libc::c_int> {
    if rc < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(rc)
    }
}

impl Pty {
    /// Opens a new pair; both ends raw (no echo, no line editing).
    pub fn open() -> io::Result<Self> {
        // SAFETY: posix_openpt takes flags only and returns a new fd or -1.
        let m = check(unsafe { libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY) })?;
        // SAFETY: `m` is a fresh fd that nothing else owns.
        let master = unsafe { OwnedFd::from_raw_fd(m) };
        // SAFETY: grantpt/unlockpt act on the valid master fd.
        check(unsafe { libc::grantpt(master.as_raw_fd()) })?;
        // SAFETY: as above.
        check(unsafe { libc::unlockpt(master.as_raw_fd()) })?;
        let mut name = [0 as libc::c_char; 128];
        // SAFETY: ptsname_r writes a NUL-terminated name of at most `name.len()` bytes into
        // the buffer, which outlives the call.
        let rc = unsafe { libc::ptsname_r(master.as_raw_fd(), name.as_mut_ptr(), name.len()) };
        if rc != 0 {
            return Err(io::Error::from_raw_os_error(rc));
        }
        // SAFETY: ptsname_r succeeded, so `name` holds a NUL-terminated string.
        let slave_path = unsafe { CStr::from_ptr(name.as_ptr()) }
            .to_string_lossy()
            .into_owned();
        let c_path = std::ffi::CString::new(slave_path.clone())
            .map_err(|_| io::Error::other("slave name holds a NUL"))?;
        // SAFETY: open reads the NUL-terminated path and returns a new fd or -1.
        let s = check(unsafe {
            libc::open(
                c_path.as_ptr(),
                libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC,
            )
        })?;
        // SAFETY: `s` is a fresh fd that nothing else owns.
        let slave = unsafe { OwnedFd::from_raw_fd(s) };
        for fd in [master.as_raw_fd(), slave.as_raw_fd()] {
            make_raw(fd)?;
        }
        // SAFETY: fcntl on the valid master fd; F_GETFL/F_SETFL take an int.
        unsafe {
            let flags = check(libc::fcntl(master.as_raw_fd(), libc::F_GETFL))?;
            check(libc::fcntl(
                master.as_raw_fd(),
                libc::F_SETFL,
                flags | libc::O_NONBLOCK,
            ))?;
        }
        Ok(Self {
            master,
            slave,
            slave_path: PathBuf::from(slave_path),
        })
    }

    /// The slave's device path, e.g. `/dev/pts/3`.
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    /// The master fd (non-blocking).
    pub fn master_fd(&self) -> libc::c_int {
        self.master.as_raw_fd()
    }

    /// The output speed the slave's user (the driver) set, Bd; `None` if unknown.
    pub fn slave_baud(&self) -> Option<u32> {
        // SAFETY: termios2 is plain data; all-zero is a valid value.
        let mut t: libc::termios2 = unsafe { std::mem::zeroed() };
        // SAFETY: TCGETS2 writes one termios2 into the valid, exclusively borrowed `t`.
        let rc = unsafe { libc::ioctl(self.slave.as_raw_fd(), libc::TCGETS2, &mut t) };
        (rc == 0).then_some(t.c_ospeed)
    }

    /// Bytes written towards the driver that it has not read yet (the slave's input queue),
    /// bytes; `None` if unknown.
    pub fn slave_queued(&self) -> Option<usize> {
        let mut n: libc::c_int = 0;
        // SAFETY: FIONREAD writes one int into the valid, exclusively borrowed `n`.
        let rc = unsafe { libc::ioctl(self.slave.as_raw_fd(), libc::FIONREAD, &mut n) };
        (rc == 0).then(|| usize::try_from(n).unwrap_or(0))
    }

    /// Reads what the driver wrote (non-blocking): bytes read, 0 when none.
    pub fn read(&self, buf: &mut [u8]) -> io::Result<usize> {
        // SAFETY: read writes at most `buf.len()` bytes into `buf`.
        let n = unsafe { libc::read(self.master_fd(), buf.as_mut_ptr().cast(), buf.len()) };
        if n < 0 {
            let e = io::Error::last_os_error();
            return match e.kind() {
                io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => Ok(0),
                _ => Err(e),
            };
        }
        Ok(n as usize)
    }

    /// Writes towards the driver (non-blocking): bytes written, possibly fewer than given
    /// when the slave's input queue is full (the rest is lost, as on a real line).
    pub fn write(&self, bytes: &[u8]) -> io::Result<usize> {
        // SAFETY: write reads at most `bytes.len()` bytes from `bytes`.
        let n = unsafe { libc::write(self.master_fd(), bytes.as_ptr().cast(), bytes.len()) };
        if n < 0 {
            let e = io::Error::last_os_error();
            return match e.kind() {
                io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => Ok(0),
                _ => Err(e),
            };
        }
        Ok(n as usize)
    }
}

fn make_raw(fd: libc::c_int) -> io::Result<()> {
    // SAFETY: termios is plain data; tcgetattr fills it from the valid fd, cfmakeraw edits
    // it in place, tcsetattr reads it.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        check(libc::tcgetattr(fd, &mut t))?;
        libc::cfmakeraw(&mut t);
        check(libc::tcsetattr(fd, libc::TCSANOW, &t))?;
    }
    Ok(())
}

/// A symlink `link → target`, removed when dropped.
pub struct Link {
    path: PathBuf,
}

impl Link {
    /// Creates the symlink, replacing an existing symlink (never a regular file).
    pub fn create(path: &Path, target: &Path) -> io::Result<Self> {
        if let Ok(meta) = std::fs::symlink_metadata(path) {
            if meta.file_type().is_symlink() {
                std::fs::remove_file(path)?;
            } else {
                return Err(io::Error::new(
                    io::ErrorKind::AlreadyExists,
                    format!("{} exists and is not a symlink", path.display()),
                ));
            }
        }
        std::os::unix::fs::symlink(target, path)?;
        Ok(Self {
            path: path.to_owned(),
        })
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}
