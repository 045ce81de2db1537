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
    // ttyname_r, not ttyname: ttyname's static buffer is shared by every thread, and two
    // tests opening ptys at once read each other's half-written name ("/dev/pts/")
    let mut buf = [0 as libc::c_char; 128];
    // SAFETY: slave is a valid fd from openpty; buf is ours and its length is given.
    let r = unsafe { libc::ttyname_r(slave, buf.as_mut_ptr(), buf.len()) };
    if r != 0 {
        // SAFETY: both fds are ours and open
        unsafe {
            libc::close(slave);
            libc::close(master);
        }
        return Err(std::io::Error::from_raw_os_error(r));
    }
    // SAFETY: ttyname_r wrote a NUL-terminated name into buf
    let name = unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .into_owned();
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

/// Whether a host holds the pty's slave open now: a master reports POLLHUP while no one does
/// (before the first open, and after the last close).
pub fn host_present(master: &std::fs::File) -> bool {
    use std::os::fd::AsRawFd;
    let mut p = libc::pollfd {
        fd: master.as_raw_fd(),
        events: libc::POLLOUT,
        revents: 0,
    };
    // SAFETY: one pollfd on this frame, timeout 0
    let r = unsafe { libc::poll(&mut p, 1, 0) };
    r >= 0 && p.revents & libc::POLLHUP == 0
}

/// Wait until a host opens the slave, for at most `limit` (None: for ever); true when it did.
/// A real device waits for its cable: frames written before the host is there would only
/// pile up in the pty (and the host throws them away as stale when it opens).
pub fn wait_for_host(master: &std::fs::File, limit: Option<std::time::Duration>) -> bool {
    let t = std::time::Instant::now();
    loop {
        if host_present(master) {
            return true;
        }
        if limit.is_some_and(|l| t.elapsed() >= l) {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_host_is_seen_when_it_opens_the_slave_and_gone_when_it_closes_it() {
        let (master, path) = open_pair().unwrap();
        assert!(!host_present(&master), "nobody opened the slave yet");
        assert!(!wait_for_host(
            &master,
            Some(std::time::Duration::from_millis(30))
        ));
        let slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .unwrap();
        assert!(wait_for_host(&master, Some(std::time::Duration::ZERO)));
        drop(slave);
        assert!(!host_present(&master), "the host went away");
    }
}
