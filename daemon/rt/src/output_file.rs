//! Creating the files a run writes (`--record`, `--summary-json`, `--histograms`): the daemon
//! may run as root next to other users, often in a shared directory such as `/tmp`, so a path
//! it is given must not let anyone redirect its writes onto a file that is not the run's.
//!
//! The rules, the same for every output:
//! - the final component is never followed when it is a symbolic link (`O_NOFOLLOW`): a
//!   symlink is refused with an error naming the path, and its target is left untouched;
//! - only a regular file is written (a FIFO, device or directory is refused), and only one
//!   owned by the effective user with no other hard link (so it cannot be someone else's file
//!   or another name of one);
//! - an existing regular file of ours is replaced (truncated), like `>` in a shell: a re-run
//!   with the same arguments overwrites its previous outputs;
//! - files are created `0600` and directories `0700` (an existing file of ours is reset to
//!   `0600`): recordings and latency logs are the run's, not the machine's.

use std::fs::File;
use std::io;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::Path;

/// Mode of every output file.
pub const FILE_MODE: u32 = 0o600;
/// Mode of every output directory the run creates.
pub const DIR_MODE: u32 = 0o700;

fn refuse(path: &Path, why: impl std::fmt::Display) -> io::Error {
    io::Error::new(
        io::ErrorKind::PermissionDenied,
        format!("{}: {why}; refusing to write it", path.display()),
    )
}

fn effective_uid() -> u32 {
    nix::unistd::geteuid().as_raw()
}

/// Checks what is at `path` now without writing anything: nothing, or a regular file of ours
/// with one link. For an output written only at the end of the run (the summary), so a bad
/// path fails before the run rather than after it.
pub fn check(path: &Path) -> io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) => check_existing(path, &m),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

fn check_existing(path: &Path, m: &std::fs::Metadata) -> io::Result<()> {
    let t = m.file_type();
    if t.is_symlink() {
        return Err(refuse(path, "is a symbolic link"));
    }
    if !t.is_file() {
        return Err(refuse(path, "exists and is not a regular file"));
    }
    if m.uid() != effective_uid() {
        return Err(refuse(
            path,
            format_args!(
                "is owned by uid {}, not by this run's uid {}",
                m.uid(),
                effective_uid()
            ),
        ));
    }
    if m.nlink() > 1 {
        return Err(refuse(
            path,
            format_args!(
                "has {} hard links (another name of the same file)",
                m.nlink()
            ),
        ));
    }
    Ok(())
}

/// Creates `path` (mode 0600) or replaces the regular file of ours that is there, never
/// following a symbolic link and never writing into another user's file.
pub fn create(path: &Path) -> io::Result<File> {
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .mode(FILE_MODE)
        // O_NONBLOCK: opening a FIFO someone put there must fail or return, not hang; it has
        // no effect on the regular file that is all we then accept.
        .custom_flags(nix::libc::O_NOFOLLOW | nix::libc::O_NONBLOCK | nix::libc::O_CLOEXEC)
        .open(path)
        .map_err(|e| {
            if e.raw_os_error() == Some(nix::libc::ELOOP) {
                refuse(path, "is a symbolic link")
            } else {
                io::Error::new(e.kind(), format!("{}: {e}", path.display()))
            }
        })?;
    // Checked on the open file, so nothing can be swapped in between the check and the write.
    check_existing(path, &file.metadata()?)?;
    file.set_len(0)?;
    file.set_permissions(std::fs::Permissions::from_mode(FILE_MODE))?;
    Ok(file)
}

/// Creates directory `dir` (and its missing parents) with mode 0700, or accepts an existing
/// directory of ours; refuses a symbolic link or another user's directory at `dir`.
pub fn create_dir(dir: &Path) -> io::Result<()> {
    match std::fs::symlink_metadata(dir) {
        Ok(m) => {
            if m.file_type().is_symlink() {
                return Err(refuse(dir, "is a symbolic link"));
            }
            if !m.is_dir() {
                return Err(refuse(dir, "exists and is not a directory"));
            }
            if m.uid() != effective_uid() {
                return Err(refuse(
                    dir,
                    format_args!(
                        "is owned by uid {}, not by this run's uid {}",
                        m.uid(),
                        effective_uid()
                    ),
                ));
            }
            Ok(())
        }
        Err(e) if e.kind() == io::ErrorKind::NotFound => std::fs::DirBuilder::new()
            .recursive(true)
            .mode(DIR_MODE)
            .create(dir)
            .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", dir.display()))),
        Err(e) => Err(io::Error::new(e.kind(), format!("{}: {e}", dir.display()))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!(
            "rotorhil-output-file-{}-{name}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("scratch dir");
        d
    }

    #[test]
    fn a_symlink_is_refused_and_its_target_left_alone() {
        let d = scratch("symlink");
        let target = d.join("target");
        std::fs::write(&target, "keep").expect("target");
        let link = d.join("link");
        std::os::unix::fs::symlink(&target, &link).expect("symlink");
        let e = create(&link).expect_err("symlink refused");
        assert!(e.to_string().contains("symbolic link"), "{e}");
        assert!(check(&link).is_err());
        assert!(create_dir(&link).is_err());
        assert_eq!(std::fs::read_to_string(&target).expect("target"), "keep");
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn files_are_0600_and_an_existing_file_of_ours_is_replaced() {
        let d = scratch("modes");
        let f = d.join("out");
        std::fs::write(&f, "old contents").expect("old");
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        drop(create(&f).expect("replaced"));
        let m = std::fs::metadata(&f).expect("meta");
        assert_eq!(m.len(), 0);
        assert_eq!(m.permissions().mode() & 0o777, FILE_MODE);
        let sub = d.join("a").join("b");
        create_dir(&sub).expect("dirs");
        assert_eq!(
            std::fs::metadata(&sub).expect("meta").permissions().mode() & 0o777,
            DIR_MODE
        );
        std::fs::remove_dir_all(d).ok();
    }

    #[test]
    fn a_hard_link_a_fifo_and_a_directory_are_refused() {
        let d = scratch("kinds");
        let f = d.join("file");
        std::fs::write(&f, "keep").expect("file");
        std::fs::hard_link(&f, d.join("link")).expect("hard link");
        assert!(create(&d.join("link")).is_err());
        assert_eq!(std::fs::read_to_string(&f).expect("file"), "keep");
        let made = std::process::Command::new("mkfifo")
            .arg(d.join("fifo"))
            .status()
            .expect("mkfifo runs");
        assert!(made.success());
        assert!(create(&d.join("fifo")).is_err());
        assert!(create(&d).is_err());
        std::fs::remove_dir_all(d).ok();
    }
}
