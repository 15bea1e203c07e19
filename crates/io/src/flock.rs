//! POSIX record locks on a whole file (`fcntl(F_SETLKW)`), the kind Radiance
//! takes on a shared ambient file (`aflock` in `ambient.c`), so that candela
//! and Radiance processes writing one file take turns.

use std::fs::File;

/// Lock kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lock {
    /// Shared (`F_RDLCK`).
    Read,
    /// Exclusive (`F_WRLCK`).
    Write,
    /// Release (`F_UNLCK`).
    Unlock,
}

/// Take (waiting as needed) or release a lock on all of `f`.
#[cfg(unix)]
pub fn lock(f: &File, kind: Lock) -> std::io::Result<()> {
    use std::os::unix::io::AsRawFd;
    let typ = match kind { Lock::Read => libc::F_RDLCK, Lock::Write => libc::F_WRLCK, Lock::Unlock => libc::F_UNLCK };
    // SAFETY: flock is plain data; zeroed means whole file from offset 0.
    let mut fl: libc::flock = unsafe { std::mem::zeroed() };
    fl.l_type = typ as _;
    fl.l_whence = libc::SEEK_SET as _;
    loop {
        // SAFETY: valid descriptor and a pointer to a live flock struct.
        let r = unsafe { libc::fcntl(f.as_raw_fd(), libc::F_SETLKW, &mut fl as *mut libc::flock) };
        if r != -1 { return Ok(()); }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted { return Err(e); }
    }
}

/// No locks where there is no `fcntl`.
#[cfg(not(unix))]
pub fn lock(_f: &File, _kind: Lock) -> std::io::Result<()> { Ok(()) }

#[cfg(test)]
mod tests {
    use super::*;

    /// Taking, converting and releasing locks succeed; a read-only
    /// descriptor cannot take a write lock, and the error comes back.
    #[test]
    fn take_and_release() {
        let p = std::env::temp_dir().join(format!("candela-flock-{}", std::process::id()));
        let f = std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(true).open(&p).unwrap();
        lock(&f, Lock::Write).unwrap();
        lock(&f, Lock::Read).unwrap();
        lock(&f, Lock::Unlock).unwrap();
        // a read-only descriptor cannot take a write lock (EBADF): errors come back
        let r = File::open(&p).unwrap();
        assert!(lock(&r, Lock::Write).is_err());
        lock(&r, Lock::Read).unwrap();
        lock(&r, Lock::Unlock).unwrap();
        let _ = std::fs::remove_file(&p);
    }
}
