//! Why a node could not be created: iceoryx2 keeps the files of a prefix in places every user
//! shares (`/dev/shm/<prefix>…`, and the root path `/tmp/iceoryx2/` with its `nodes/` and
//! `services/` directories). Its per-prefix management segment is created readable and
//! writable by everyone (0666, hard-coded in iceoryx2 0.10: no configuration or umask changes
//! it), and any local user can create those names first. A file of the prefix that another
//! user owns then makes every later node fail (`UnableToGenerateUniqueNodeId`, or a
//! permission error). This finds such files so the error can name them and their owner.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use iceoryx2::prelude::*;

/// A file of a prefix (or a directory iceoryx2 needs) that another user owns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ForeignFile {
    pub path: PathBuf,
    pub owner_uid: u32,
}

/// Where POSIX shared memory objects live on Linux.
const SHM_DIR: &str = "/dev/shm";

/// Our effective uid: the owner of our own `/proc/self` (no libc call needed).
fn our_uid() -> Option<u32> {
    std::fs::metadata("/proc/self").ok().map(|m| m.uid())
}

/// The files and directories of `prefix` under `/dev/shm` and iceoryx2's root path (and those
/// directories themselves) that another user owns. Best effort: unreadable places are skipped.
pub fn of_prefix(prefix: &str, config: &Config) -> Vec<ForeignFile> {
    let Some(me) = our_uid() else {
        return Vec::new();
    };
    let root = PathBuf::from(config.global.root_path().to_string());
    let mut found = Vec::new();
    let mut check = |path: &Path| {
        if let Ok(m) = std::fs::symlink_metadata(path) {
            if m.uid() != me {
                found.push(ForeignFile {
                    path: path.to_path_buf(),
                    owner_uid: m.uid(),
                });
            }
        }
    };
    // The shared directories: owned by another user (and not world-writable) they block all.
    for dir in [
        root.clone(),
        root.join(config.global.node.directory.to_string()),
        root.join(config.global.service.directory.to_string()),
    ] {
        if let Ok(m) = std::fs::metadata(&dir) {
            if m.mode() & 0o002 == 0 {
                check(&dir);
            }
        }
    }
    for dir in [
        PathBuf::from(SHM_DIR),
        root.clone(),
        root.join(config.global.node.directory.to_string()),
        root.join(config.global.service.directory.to_string()),
    ] {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                check(&e.path());
            }
        }
    }
    found
}

/// What to tell the user about `files` of `prefix`.
pub fn advice(prefix: &str, files: &[ForeignFile]) -> String {
    let me = our_uid().map_or("unknown".to_owned(), |u| u.to_string());
    let list: Vec<String> = files
        .iter()
        .take(5)
        .map(|f| format!("{} (owner uid {})", f.path.display(), f.owner_uid))
        .collect();
    let more = files.len().saturating_sub(5);
    format!(
        "the iceoryx2 prefix {prefix:?} is blocked by files another user owns (we are uid {me}): {}{}; \
         use another --iceoryx2-prefix, or have their owner (or root) remove them once no rotorhil \
         process of that prefix runs (see docs/security.md)",
        list.join(", "),
        if more > 0 {
            format!(" and {more} more")
        } else {
            String::new()
        }
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_advice_names_each_file_its_owner_and_what_to_do() {
        let files = vec![ForeignFile {
            path: "/dev/shm/pnode.0_10_0.global_mgmt".into(),
            owner_uid: 4242,
        }];
        let text = advice("p", &files);
        assert!(
            text.contains("/dev/shm/pnode.0_10_0.global_mgmt (owner uid 4242)"),
            "{text}"
        );
        assert!(text.contains("another --iceoryx2-prefix"), "{text}");
    }

    #[test]
    fn our_own_files_are_not_foreign() {
        let prefix = format!("rhforeign{}", std::process::id());
        let path = Path::new(SHM_DIR).join(format!("{prefix}x"));
        std::fs::write(&path, b"").expect("a file in /dev/shm");
        let found = of_prefix(&prefix, &Config::default());
        std::fs::remove_file(&path).ok();
        assert!(found.iter().all(|f| f.path != path), "{found:?}");
    }
}
