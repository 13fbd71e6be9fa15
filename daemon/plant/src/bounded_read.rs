//! Reading a configuration file with a size limit: a rig, controller or rotor file is a few
//! kilobytes, so a path that names `/dev/zero`, a FIFO or a multi-gigabyte file is refused with
//! a clear error instead of reading until memory runs out.

use std::io::Read;
use std::path::Path;

/// Largest rig or controller file (TOML) read: the built-in rig is 7 kB.
pub const MAX_TOML_FILE_BYTES: u64 = 1 << 20;

/// Largest rotor file read: a station row is under 100 bytes, so the largest accepted rotor
/// ([`crate::rotor_file::MAX_STATIONS`] rows) fits many times over.
pub const MAX_ROTOR_FILE_BYTES: u64 = 16 << 20;

/// The text of the regular file at `path`, refused when it is not a regular file (a device,
/// FIFO, socket or folder) or longer than `limit_bytes`. The limit is enforced on the bytes
/// read, not only on the size the file system reports, so a file that grows is bounded too.
pub fn read_text(path: &Path, limit_bytes: u64) -> std::io::Result<String> {
    use std::os::unix::fs::OpenOptionsExt;
    // O_NONBLOCK: opening a FIFO for reading would otherwise wait for a writer before the
    // regular-file check below could refuse it (no effect on regular files).
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a device, FIFO, socket or folder is not read)",
        ));
    }
    let too_big = || {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "larger than the limit of {limit_bytes} bytes ({} MiB) for this kind of file",
                limit_bytes >> 20
            ),
        )
    };
    if meta.len() > limit_bytes {
        return Err(too_big());
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(limit_bytes + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit_bytes {
        return Err(too_big());
    }
    String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text ({e})"),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fifo_is_refused_without_waiting_for_a_writer() {
        let dir = std::env::temp_dir().join(format!("rotorhil-fifo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch dir");
        let fifo = dir.join("rotor.txt");
        let _ = std::fs::remove_file(&fifo);
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .expect("mkfifo runs");
        assert!(made.success(), "mkfifo {}", fifo.display());
        let (tx, rx) = std::sync::mpsc::channel();
        let path = fifo.clone();
        std::thread::spawn(move || {
            let _ = tx.send(read_text(&path, 1024).map_err(|e| e.to_string()));
        });
        let result = rx
            .recv_timeout(std::time::Duration::from_secs(20))
            .expect("read_text returned instead of waiting for a writer");
        let e = result.expect_err("a FIFO is refused");
        assert!(e.contains("not a regular file"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn devices_folders_and_big_files_are_refused() {
        let e = read_text(Path::new("/dev/zero"), 1024).expect_err("a device");
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let e = read_text(Path::new("/"), 1024).expect_err("a folder");
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let dir = std::env::temp_dir().join(format!("rotorhil-bounded-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let f = dir.join("big.txt");
        std::fs::write(&f, vec![b'a'; 2048]).expect("write");
        let e = read_text(&f, 1024).expect_err("too big");
        assert!(e.to_string().contains("limit of 1024 bytes"), "{e}");
        assert_eq!(read_text(&f, 2048).expect("at the limit").len(), 2048);
        std::fs::write(&f, [0xff, 0xfe]).expect("write");
        let e = read_text(&f, 1024).expect_err("not UTF-8");
        assert!(e.to_string().contains("UTF-8"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
