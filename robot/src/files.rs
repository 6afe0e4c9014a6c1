//! Reading the files a user names (maps, worlds, configurations, keys, missions) with bounds:
//! regular files only, of a limited size, with errors that name the file; and writing the
//! files a run leaves (`OutputFile`): checked before the run, replaced whole after it.

use anyhow::{bail, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The largest map, image or world file read, bytes: a 16384 × 16384 MovingAI map is 270 MB.
pub const MAX_MAP_BYTES: u64 = 512 << 20;
/// The largest configuration file read, bytes (64 sonars and every key take about 10 kB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// The largest mission file read, bytes (a QGroundControl plan of 10 000 waypoints takes about
/// 5 MB).
pub const MAX_MISSION_BYTES: u64 = 64 << 20;

/// The bytes of the regular file at `path`, of at most `max` bytes; `what` names it in the
/// error. A device, a pipe or a directory is refused before anything is read from it.
pub fn read_file(path: &Path, what: &str, max: u64) -> Result<Vec<u8>> {
    let shown = path.display();
    let meta = std::fs::metadata(path).with_context(|| format!("cannot read {what} {shown}"))?;
    if !meta.is_file() {
        bail!("cannot read {what} {shown}: not a regular file");
    }
    if meta.len() > max {
        bail!(
            "cannot read {what} {shown}: {} bytes, more than the {max} read",
            meta.len()
        );
    }
    let mut bytes = Vec::new();
    use std::io::Read;
    std::fs::File::open(path)
        .and_then(|f| f.take(max + 1).read_to_end(&mut bytes))
        .with_context(|| format!("cannot read {what} {shown}"))?;
    if bytes.len() as u64 > max {
        bail!("cannot read {what} {shown}: it grew past {max} bytes as it was read");
    }
    Ok(bytes)
}

/// [`read_file`] as UTF-8 text, without the byte order mark an editor may have begun it with
/// (see [`models::text::file_text`]).
pub fn read_text(path: &Path, what: &str, max: u64) -> Result<String> {
    models::text::file_text(read_file(path, what, max)?)
        .map_err(|e| anyhow::anyhow!("cannot read {what} {}: {e}", path.display()))
}

/// A file a command writes when it has something to put there (results, a map, a mission).
///
/// It is checked when the command starts, so that a path that cannot be written is said before
/// the work rather than after it, but nothing is made or emptied there: an earlier file stays as
/// it was until [`OutputFile::replace`] puts the new contents in its place, whole (a new file
/// beside it, flushed to the disk, renamed over it), so that a reader, or a program killed while
/// it writes, never meets half a file, and a run that writes nothing leaves nothing (an empty
/// results table or map would read as a broken one).
pub struct OutputFile {
    path: PathBuf,
    /// Where a new version is written before it is renamed over `path`.
    part: PathBuf,
    /// What the file is, for errors: "the map", "the results".
    what: String,
}

impl OutputFile {
    /// Checks that `path` can be written: an existing file opened for writing (not emptied),
    /// and a new file made and taken away again beside it; `what` names it in errors ("the
    /// map").
    pub fn open(path: &Path, what: &str) -> Result<OutputFile> {
        let shown = path.display();
        if path.is_dir() {
            bail!("cannot write {what} to {shown}: a directory is there");
        }
        let exists = path.exists();
        if exists {
            // A file the user made read-only stays theirs, although a rename could replace it.
            std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .with_context(|| format!("cannot write {what} to {shown}"))?;
        }
        let mut part = path.as_os_str().to_owned();
        part.push(".part");
        let file = OutputFile {
            path: path.to_path_buf(),
            part: PathBuf::from(part),
            what: what.to_string(),
        };
        std::fs::File::create(&file.part)
            .and_then(|_| std::fs::remove_file(&file.part))
            .with_context(|| {
                if exists {
                    format!("cannot write {what} to {shown}: no new file can be made beside it")
                } else {
                    format!("cannot write {what} to {shown}")
                }
            })?;
        Ok(file)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Replaces what the file holds with `bytes`: written to a new file beside it, flushed to
    /// the disk, then renamed over it. Calls must not overlap.
    pub fn replace(&self, bytes: &[u8]) -> Result<()> {
        let written = std::fs::File::create(&self.part).and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        });
        if let Err(e) = written.and_then(|()| std::fs::rename(&self.part, &self.path)) {
            let _ = std::fs::remove_file(&self.part);
            return Err(e)
                .with_context(|| format!("cannot write {} to {}", self.what, self.path.display()));
        }
        // The rename on the disk too: the folder's entry.
        #[cfg(unix)]
        {
            let dir = match self.path.parent() {
                Some(d) if !d.as_os_str().is_empty() => d,
                _ => Path::new("."),
            };
            let _ = std::fs::File::open(dir).and_then(|d| d.sync_all());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh temporary folder for one test, removed when the test drops it.
    struct Scratch(PathBuf);
    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
    fn scratch(name: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("agvnav-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn an_output_file_is_made_only_by_its_first_write_and_an_earlier_one_kept_until_then() {
        let tmp = scratch("first-write");
        let dir = &tmp.0;
        let path = dir.join("out.csv");
        let out = OutputFile::open(&path, "the results").unwrap();
        assert!(names(dir).is_empty(), "{:?}", names(dir));
        drop(out);
        assert!(names(dir).is_empty());
        let out = OutputFile::open(&path, "the results").unwrap();
        out.replace(b"a,b\n").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"a,b\n");
        // Opened again: the earlier contents stay until they are replaced, whole.
        let again = OutputFile::open(&path, "the results").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"a,b\n");
        drop(again);
        assert_eq!(std::fs::read(&path).unwrap(), b"a,b\n");
        out.replace(b"c\n").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"c\n");
        assert_eq!(names(dir), ["out.csv"]);
    }

    #[test]
    fn a_path_that_cannot_be_written_is_refused_when_opened_with_its_name() {
        let tmp = scratch("refused");
        let dir = &tmp.0;
        let e = format!("{:#}", OutputFile::open(dir, "the map").err().unwrap());
        assert!(
            e.contains("the map") && e.contains("a directory is there"),
            "{e}"
        );
        let missing = dir.join("no/such/folder/m.yaml");
        let e = format!("{:#}", OutputFile::open(&missing, "the map").err().unwrap());
        assert!(
            e.contains("cannot write the map to") && e.contains("m.yaml"),
            "{e}"
        );
        assert!(!dir.join("no").exists());
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            // A read-only file is not replaced, though its folder would let a rename do it.
            let kept = dir.join("kept.csv");
            std::fs::write(&kept, b"mine\n").unwrap();
            std::fs::set_permissions(&kept, std::fs::Permissions::from_mode(0o444)).unwrap();
            // Under a superuser every file is writable; nothing to check then.
            if std::fs::OpenOptions::new().write(true).open(&kept).is_err() {
                let e = format!(
                    "{:#}",
                    OutputFile::open(&kept, "the results").err().unwrap()
                );
                assert!(e.contains("cannot write the results to"), "{e}");
                assert_eq!(std::fs::read(&kept).unwrap(), b"mine\n");
            }
        }
    }
}
