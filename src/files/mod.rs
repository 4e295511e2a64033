//! Files psac reads from outside and files it writes. A file read is a regular file (a FIFO,
//! a directory or a device where a file belongs is refused by name, never waited on) of at
//! most a stated size; a file written goes through a fresh temporary beside it, created new
//! and never through a symbolic link, then renamed over the target, so that a link planted
//! at a run's file or temporary name redirects nothing.

pub mod provenance;

use std::fs::{File, OpenOptions};
use std::io::{Error, ErrorKind, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The most a config, sweep or scenario file may hold (bytes).
pub const TEXT_MAX: u64 = 16 << 20;

/// Opens `path` for reading if it is a regular file: a FIFO is opened without waiting for a
/// writer and then refused, as are directories and devices.
pub fn open_regular(path: &Path) -> std::io::Result<File> {
    let mut options = OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options.open(path)?;
    let kind = file.metadata()?.file_type();
    if kind.is_file() {
        return Ok(file);
    }
    let what = if kind.is_dir() {
        "a directory"
    } else {
        #[cfg(unix)]
        {
            use std::os::unix::fs::FileTypeExt;
            if kind.is_fifo() {
                "a FIFO"
            } else if kind.is_socket() {
                "a socket"
            } else {
                "a device"
            }
        }
        #[cfg(not(unix))]
        {
            "not a file"
        }
    };
    Err(Error::new(
        ErrorKind::InvalidInput,
        format!("is {what}, not a regular file"),
    ))
}

/// Reads `path`, a regular file of at most `max` bytes.
pub fn read_regular(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    let file = open_regular(path)?;
    let len = file.metadata()?.len();
    if len > max {
        return Err(too_big(len, max));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    // A file that grows while it is read stops at the limit too.
    file.take(max + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(too_big(bytes.len() as u64, max));
    }
    Ok(bytes)
}

/// [`read_regular`] as UTF-8 text.
pub fn read_text(path: &Path, max: u64) -> std::io::Result<String> {
    String::from_utf8(read_regular(path, max)?)
        .map_err(|_| Error::new(ErrorKind::InvalidData, "is not UTF-8 text"))
}

fn too_big(len: u64, max: u64) -> Error {
    Error::new(
        ErrorKind::InvalidInput,
        format!("holds {len} bytes, more than the {max} such a file may"),
    )
}

/// A temporary name beside `path`, unique to this process and call: `.NAME.PID.N.tmp.EXT`
/// (the extension kept, for writers that choose a format by it).
pub fn temp_beside(path: &Path) -> PathBuf {
    static N: AtomicU64 = AtomicU64::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.{n}.tmp{ext}", std::process::id()))
}

/// Creates `path` new for writing, never through a symbolic link (an existing file or link
/// there is an error).
pub fn create_new(path: &Path) -> std::io::Result<File> {
    let mut options = OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NOFOLLOW);
    }
    options.open(path)
}

/// `e` with `path` in its message (its kind kept): for the errors that would not name the file
/// (disk full, a directory where the file belongs).
pub fn named(path: &Path) -> impl Fn(Error) -> Error + '_ {
    move |e| Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// Opens the existing file `path` to append to it, never through a symbolic link.
pub fn open_append(path: &Path) -> std::io::Result<File> {
    let mut options = OpenOptions::new();
    options.append(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NOFOLLOW);
    }
    options.open(path)
}

/// Writes a file through `write` into a fresh temporary beside `path`, then renames it over
/// `path` (which, if a symbolic link, is replaced, not followed). A directory where the file
/// belongs is refused by name.
pub fn write_with(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    refuse_directory(path)?;
    let tmp = temp_beside(path);
    let result = (|| {
        let mut out = std::io::BufWriter::new(create_new(&tmp)?);
        write(&mut out)?;
        out.into_inner().map_err(|e| e.into_error())?.sync_data()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// [`write_with`] of `bytes`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_with(path, |out| out.write_all(bytes))
}

/// Renders a file through `render`, which writes the path it is given (a plotting backend
/// choosing its format by the extension), at a fresh temporary name beside `path`, then
/// renames it over `path`.
pub fn render_to(
    path: &Path,
    render: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), String> {
    refuse_directory(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let tmp = temp_beside(path);
    let result = render(&tmp)
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display())));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn refuse_directory(path: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => Err(Error::new(
            ErrorKind::InvalidInput,
            "is a directory, where a file belongs",
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("psac-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn only_regular_files_of_a_bounded_size_are_read() {
        let d = scratch("read");
        let f = d.join("a.toml");
        std::fs::write(&f, "x = 1\n").unwrap();
        assert_eq!(read_text(&f, 100).unwrap(), "x = 1\n");
        let e = read_regular(&f, 3).unwrap_err().to_string();
        assert!(e.contains("6 bytes, more than the 3"), "{e}");
        let e = read_regular(&d, 100).unwrap_err().to_string();
        assert!(e.contains("is a directory"), "{e}");
        #[cfg(unix)]
        {
            // A FIFO with no writer: refused at once, not waited on.
            let fifo = d.join("fifo");
            let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
            assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
            let e = read_regular(&fifo, 100).unwrap_err().to_string();
            assert!(e.contains("is a FIFO"), "{e}");
        }
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        assert!(read_text(&f, 100)
            .unwrap_err()
            .to_string()
            .contains("UTF-8"));
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    #[cfg(unix)]
    fn writes_replace_a_planted_link_and_never_follow_it() {
        let d = scratch("write");
        let victim = d.join("victim");
        std::fs::write(&victim, "precious").unwrap();
        let target = d.join("config.toml");
        std::os::unix::fs::symlink(&victim, &target).unwrap();
        write_atomic(&target, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
        assert!(!std::fs::symlink_metadata(&target).unwrap().is_symlink());
        // create_new refuses a link (or anything) at its name.
        let link = d.join("tmp");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        assert!(create_new(&link).is_err());
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
        // A directory where the file belongs is named.
        std::fs::create_dir(d.join("dir")).unwrap();
        let e = write_atomic(&d.join("dir"), b"x").unwrap_err().to_string();
        assert!(e.contains("is a directory"), "{e}");
        // Nothing is left behind: no temporaries.
        let names: Vec<String> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
