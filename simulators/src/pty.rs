//! Pseudo-terminal pairs: the simulator holds the master and prints the slave's path, which
//! the daemon opens exactly as it would open /dev/ttyUSB0.

use std::os::fd::FromRawFd;

/// Make reads and writes on `f` non-blocking (so a reader thread can be stopped, and a pty
/// master read before its slave is open returns EIO at once instead of hanging). The flag
/// belongs to the open file description: clones of `f` share it.
pub fn set_nonblocking(f: &std::fs::File) {
    use std::os::fd::AsRawFd;
    // SAFETY: fcntl on a valid fd owned by `f`
    unsafe {
        let fl = libc::fcntl(f.as_raw_fd(), libc::F_GETFL);
        libc::fcntl(f.as_raw_fd(), libc::F_SETFL, fl | libc::O_NONBLOCK);
    }
}

/// Create a pty pair in raw mode; returns the master and the slave's path. The slave is
/// closed again, so the first to open it is the daemon.
pub fn open_pair() -> std::io::Result<(std::fs::File, String)> {
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes two fds; null name/termios/winsize are allowed.
    let r = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: slave is a valid fd from openpty; ttyname returns a static buffer we copy.
    let name = unsafe {
        let p = libc::ttyname(slave);
        if p.is_null() {
            libc::close(slave);
            libc::close(master);
            return Err(std::io::Error::last_os_error());
        }
        std::ffi::CStr::from_ptr(p).to_string_lossy().into_owned()
    };
    // SAFETY: termios is plain data; the fds are valid.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        libc::tcgetattr(slave, &mut t);
        libc::cfmakeraw(&mut t);
        libc::tcsetattr(slave, libc::TCSANOW, &t);
        libc::close(slave);
        // openpty's fds are inherited by child processes: a daemon started after this would
        // hold the master open, and an unplugged rig (the master closed) would never hang up
        libc::fcntl(master, libc::F_SETFD, libc::FD_CLOEXEC);
        Ok((std::fs::File::from_raw_fd(master), name))
    }
}
