//! Where the control socket lives, and how it is claimed and given back without ever touching
//! a file that is not ours.
//!
//! The default is one socket per instance in the user's runtime directory,
//! `$XDG_RUNTIME_DIR/rotorhil/<rig>-<prefix>.sock` (`/run/rotorhil/` for root), so two runs
//! with different prefixes never collide and no other user can squat the path (the directory is
//! ours and 0700). `rotorhil ctl` derives the same path from the same rig and prefix.

use std::ffi::OsString;
use std::io::{Error, ErrorKind};
use std::os::unix::fs::{DirBuilderExt, FileTypeExt, MetadataExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};

/// The directory under the runtime directory that holds rotorhil's sockets.
pub const SOCKET_DIR_NAME: &str = "rotorhil";

/// The runtime directory root uses (systemd's `RuntimeDirectory=rotorhil` is the same path).
pub const ROOT_SOCKET_DIR: &str = "/run/rotorhil";

/// `sun_path` holds 108 bytes including the terminating NUL.
const MAX_SOCKET_PATH_BYTES: usize = 107;

/// The effective user id of this process.
pub fn current_uid() -> u32 {
    nix::unistd::geteuid().as_raw()
}

/// The user id of the process at the other end of a connected Unix socket (SO_PEERCRED).
pub fn peer_uid(stream: &UnixStream) -> std::io::Result<u32> {
    nix::sys::socket::getsockopt(stream, nix::sys::socket::sockopt::PeerCredentials)
        .map(|c| c.uid())
        .map_err(Error::from)
}

/// The per-instance default socket of rig `rig_name` and iceoryx2 prefix `prefix` for the
/// calling user: the daemon listens there and `rotorhil ctl` connects there.
pub fn default_socket_path(rig_name: &str, prefix: &str) -> Result<PathBuf, String> {
    default_socket_path_for(
        current_uid(),
        std::env::var_os("XDG_RUNTIME_DIR"),
        rig_name,
        prefix,
    )
}

/// [`default_socket_path`] for a given user id and `XDG_RUNTIME_DIR` (for tests).
pub fn default_socket_path_for(
    uid: u32,
    xdg_runtime_dir: Option<OsString>,
    rig_name: &str,
    prefix: &str,
) -> Result<PathBuf, String> {
    let dir = if uid == 0 {
        // Root's environment may carry a user's XDG_RUNTIME_DIR (sudo): never use it.
        PathBuf::from(ROOT_SOCKET_DIR)
    } else {
        match xdg_runtime_dir.map(PathBuf::from) {
            Some(d) if d.is_absolute() => d.join(SOCKET_DIR_NAME),
            Some(d) => {
                return Err(format!(
                    "XDG_RUNTIME_DIR={} is not an absolute path, so there is no runtime directory \
                 for the control socket; pass --control-socket PATH (a path in a directory only \
                 you can write)",
                    d.display()
                ))
            }
            None => {
                return Err(
                    "XDG_RUNTIME_DIR is not set, so there is no runtime directory for \
                 the control socket; pass --control-socket PATH (a path in a directory only you \
                 can write)"
                        .to_owned(),
                )
            }
        }
    };
    let path = dir.join(socket_file_name(rig_name, prefix));
    let len = path.as_os_str().len();
    if len > MAX_SOCKET_PATH_BYTES {
        return Err(format!(
            "the default control socket {} is {len} bytes long, more than a Unix socket path \
             may be ({MAX_SOCKET_PATH_BYTES}); use a shorter rig name or prefix, or pass \
             --control-socket PATH",
            path.display()
        ));
    }
    Ok(path)
}

/// `<rig>-<prefix>.sock`, with every byte other than `A-Z a-z 0-9 _ . -` written `%XX`, so
/// the name is one path component and different names stay different.
pub fn socket_file_name(rig_name: &str, prefix: &str) -> String {
    fn encode(s: &str, out: &mut String) {
        for b in s.bytes() {
            if b.is_ascii_alphanumeric() || matches!(b, b'_' | b'.' | b'-') {
                out.push(b as char);
            } else {
                out.push_str(&format!("%{b:02X}"));
            }
        }
    }
    let mut name = String::new();
    encode(rig_name, &mut name);
    name.push('-');
    encode(prefix, &mut name);
    name.push_str(".sock");
    name
}

/// Creates `dir` (mode 0700) if it is missing, and checks that it is a real directory (not a
/// symbolic link) owned by us that nobody else can write: otherwise another user could
/// replace our socket with theirs.
pub fn prepare_socket_dir(dir: &Path) -> std::io::Result<()> {
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == ErrorKind::AlreadyExists => {}
        Err(e) => {
            return Err(Error::new(
                e.kind(),
                format!(
                "cannot create the control socket's directory {}: {e}; pass --control-socket PATH",
                dir.display()
            ),
            ))
        }
    }
    check_socket_dir(dir)
}

/// The checks of [`prepare_socket_dir`] without creating anything.
pub fn check_socket_dir(dir: &Path) -> std::io::Result<()> {
    let refuse = |why: String| {
        Err(Error::new(
            ErrorKind::PermissionDenied,
            format!(
                "refusing the control socket's directory {}: {why}",
                dir.display()
            ),
        ))
    };
    let m = std::fs::symlink_metadata(dir)?;
    if !m.file_type().is_dir() {
        return refuse("it is not a directory (a symbolic link is not followed)".to_owned());
    }
    let me = current_uid();
    if m.uid() != me {
        return refuse(format!(
            "it is owned by uid {}, not by us (uid {me})",
            m.uid()
        ));
    }
    let mode = m.permissions().mode() & 0o7777;
    if mode & 0o022 != 0 {
        return refuse(format!(
            "its mode {mode:04o} lets others write in it (expected 0700)"
        ));
    }
    Ok(())
}

/// A listening socket we created, removed at drop only if the path still holds it.
#[derive(Debug)]
pub struct BoundSocket {
    pub listener: UnixListener,
    path: PathBuf,
    dev: u64,
    ino: u64,
}

impl BoundSocket {
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for BoundSocket {
    fn drop(&mut self) {
        // Someone may have replaced our socket since: remove only the inode we created.
        if let Ok(m) = std::fs::symlink_metadata(&self.path) {
            if m.file_type().is_socket() && m.dev() == self.dev && m.ino() == self.ino {
                let _ = std::fs::remove_file(&self.path);
            }
        }
    }
}

/// Binds a listening socket at `path`, mode 0600 from its creation.
///
/// Whatever is at the path already is left alone unless it is a dead socket of ours (left by
/// a crashed run): a file, directory or symbolic link is refused, a socket of another user is
/// refused, and a socket that answers belongs to another daemon and is refused.
pub fn bind_socket(path: &Path) -> std::io::Result<BoundSocket> {
    let shown = path.display();
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == ErrorKind::NotFound => {}
        Err(e) => return Err(Error::new(e.kind(), format!("cannot inspect {shown}: {e}"))),
        Ok(m) => {
            let ft = m.file_type();
            let what = if ft.is_symlink() {
                Some("a symbolic link")
            } else if ft.is_dir() {
                Some("a directory")
            } else if ft.is_file() {
                Some("a regular file")
            } else if !ft.is_socket() {
                Some("a special file")
            } else {
                None
            };
            if let Some(what) = what {
                return Err(Error::new(
                    ErrorKind::AlreadyExists,
                    format!("{shown} exists and is {what}, not a socket: refusing to replace it (remove it yourself, or choose another --control-socket)"),
                ));
            }
            let me = current_uid();
            if m.uid() != me {
                return Err(Error::new(
                    ErrorKind::PermissionDenied,
                    format!(
                        "{shown} is a socket owned by uid {}, not by us (uid {me}): refusing to replace it",
                        m.uid()
                    ),
                ));
            }
            match UnixStream::connect(path) {
                Ok(_) => {
                    return Err(Error::new(
                        ErrorKind::AddrInUse,
                        format!("another daemon is serving on {shown}"),
                    ))
                }
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => {
                    // Dead, and ours: a leftover of a run that did not clean up. Remove it only
                    // if it is still the same inode we inspected.
                    let again = std::fs::symlink_metadata(path)?;
                    if again.dev() != m.dev() || again.ino() != m.ino() {
                        return Err(Error::new(
                            ErrorKind::AlreadyExists,
                            format!("{shown} changed while it was checked: refusing to remove it"),
                        ));
                    }
                    std::fs::remove_file(path).map_err(|e| {
                        Error::new(
                            e.kind(),
                            format!("cannot remove the stale socket {shown}: {e}"),
                        )
                    })?;
                }
                Err(e) => {
                    return Err(Error::new(
                        e.kind(),
                        format!(
                            "cannot tell whether the socket {shown} is stale ({e}): leaving it"
                        ),
                    ))
                }
            }
        }
    }
    // bind() creates the file with 0777 & ~umask: with umask 0177 it is 0600 from the start,
    // so there is no moment in which another user could connect. The umask is the process's,
    // so it is put back at once.
    let old = nix::sys::stat::umask(nix::sys::stat::Mode::from_bits_truncate(0o177));
    let bound = UnixListener::bind(path);
    nix::sys::stat::umask(old);
    let listener = bound.map_err(|e| Error::new(e.kind(), format!("cannot bind {shown}: {e}")))?;
    let m = std::fs::symlink_metadata(path)?;
    let socket = BoundSocket {
        listener,
        path: path.to_owned(),
        dev: m.dev(),
        ino: m.ino(),
    };
    if m.permissions().mode() & 0o777 != 0o600 {
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))?;
    }
    Ok(socket)
}

/// The socket the daemon serves on: `explicit` (`--control-socket`), else the rig's
/// `daemon.control_socket_path`, else the per-instance default, whose directory is created
/// (0700) and checked.
pub fn daemon_socket_path(
    explicit: Option<&Path>,
    from_rig: Option<&Path>,
    rig_name: &str,
    prefix: &str,
) -> std::io::Result<PathBuf> {
    if let Some(p) = explicit.or(from_rig) {
        return Ok(p.to_owned());
    }
    let path = default_socket_path(rig_name, prefix).map_err(Error::other)?;
    if let Some(dir) = path.parent() {
        prepare_socket_dir(dir)?;
    }
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "rotorhil-socket-path-{}-{name}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("scratch dir");
        d
    }

    #[test]
    fn the_default_is_per_user_and_per_instance() {
        let user = default_socket_path_for(1000, Some("/run/user/1000".into()), "rk4", "rotorhil");
        assert_eq!(
            user.unwrap(),
            PathBuf::from("/run/user/1000/rotorhil/rk4-rotorhil.sock")
        );
        let root = default_socket_path_for(0, Some("/run/user/1000".into()), "rk4", "run-2");
        assert_eq!(root.unwrap(), PathBuf::from("/run/rotorhil/rk4-run-2.sock"));
        let none = default_socket_path_for(1000, None, "rk4", "rotorhil").unwrap_err();
        assert!(
            none.contains("XDG_RUNTIME_DIR") && none.contains("--control-socket"),
            "{none}"
        );
        let relative = default_socket_path_for(1000, Some("run".into()), "rk4", "p").unwrap_err();
        assert!(relative.contains("not an absolute path"), "{relative}");
        let long =
            default_socket_path_for(1000, Some("/run/user/1000".into()), "rk4", &"p".repeat(100))
                .unwrap_err();
        assert!(long.contains("more than a Unix socket path"), "{long}");
    }

    #[test]
    fn names_are_one_component_and_stay_distinct() {
        assert_eq!(socket_file_name("rk4", "rotorhil"), "rk4-rotorhil.sock");
        assert_eq!(socket_file_name("../x", "a/b"), "..%2Fx-a%2Fb.sock");
        assert_ne!(socket_file_name("a b", "c"), socket_file_name("a_b", "c"));
        assert_ne!(socket_file_name("a%20b", "c"), socket_file_name("a b", "c"));
        assert!(!socket_file_name("é\0", "\n").contains(['/', '\0', '\n']));
    }

    #[test]
    fn the_socket_dir_is_created_0700_and_a_dir_others_can_write_is_refused() {
        let d = scratch("dir");
        let dir = d.join("rotorhil");
        prepare_socket_dir(&dir).expect("created");
        let mode = std::fs::metadata(&dir).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
        prepare_socket_dir(&dir).expect("an existing dir of ours is fine");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = prepare_socket_dir(&dir).unwrap_err().to_string();
        assert!(e.contains("0777") && e.contains("others write"), "{e}");
        let link = d.join("link");
        std::os::unix::fs::symlink(&d, &link).unwrap();
        let e = prepare_socket_dir(&link).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn a_file_or_symlink_at_the_path_is_never_replaced() {
        // Issue 9 item 8: the stale-socket check deleted whatever was at the path.
        let d = scratch("file");
        let file = d.join("precious.txt");
        std::fs::write(&file, "keep me").unwrap();
        let e = bind_socket(&file).unwrap_err().to_string();
        assert!(e.contains("regular file") && e.contains("refusing"), "{e}");
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");
        let link = d.join("link.sock");
        std::os::unix::fs::symlink(&file, &link).unwrap();
        let e = bind_socket(&link).unwrap_err().to_string();
        assert!(e.contains("symbolic link"), "{e}");
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        // A dangling symlink is not followed either (bind would create its target).
        let dangling = d.join("dangling.sock");
        std::os::unix::fs::symlink(d.join("elsewhere.sock"), &dangling).unwrap();
        assert!(bind_socket(&dangling).is_err());
        assert!(!d.join("elsewhere.sock").exists());
        let sub = d.join("sub");
        std::fs::create_dir(&sub).unwrap();
        assert!(bind_socket(&sub)
            .unwrap_err()
            .to_string()
            .contains("a directory"));
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn a_live_socket_is_refused_and_a_dead_one_of_ours_is_replaced() {
        let d = scratch("live");
        let path = d.join("ctl.sock");
        let first = bind_socket(&path).expect("binds");
        let mode = std::fs::symlink_metadata(&path)
            .unwrap()
            .permissions()
            .mode()
            & 0o777;
        assert_eq!(mode, 0o600);
        let e = bind_socket(&path).unwrap_err().to_string();
        assert!(e.contains("another daemon is serving on"), "{e}");
        drop(first);
        // Dead: the listener closed but the file left behind (as by a crash).
        drop(UnixListener::bind(&path).expect("binds"));
        assert!(path.exists());
        let second = bind_socket(&path).expect("a stale socket of ours is replaced");
        drop(second);
        assert!(!path.exists(), "our socket is removed at drop");
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn at_drop_only_the_socket_we_created_is_removed() {
        let d = scratch("replaced");
        let path = d.join("ctl.sock");
        let s = bind_socket(&path).expect("binds");
        std::fs::remove_file(&path).unwrap();
        std::fs::write(&path, "someone else's").unwrap();
        drop(s);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "someone else's");
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn a_socket_of_another_user_is_refused() {
        if current_uid() != 0 {
            eprintln!("skipped: needs root to give a socket to another user");
            return;
        }
        let d = scratch("other");
        let path = d.join("ctl.sock");
        drop(UnixListener::bind(&path).expect("binds"));
        std::os::unix::fs::lchown(&path, Some(65534), Some(65534)).unwrap();
        let e = bind_socket(&path).unwrap_err().to_string();
        assert!(e.contains("owned by uid 65534"), "{e}");
        assert!(path.exists(), "left alone");
        std::fs::remove_dir_all(d).ok();
    }
}
