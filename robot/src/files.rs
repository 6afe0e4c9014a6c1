//! Reading the files a user names (maps, worlds, configurations, keys, missions) with bounds:
//! regular files only, of a limited size, with errors that name the file; and writing the
//! files a run leaves (`OutputFile`): checked before the run, replaced whole after it.

use anyhow::{bail, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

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
/// It is opened when the command starts, so that a path that cannot be written is said before
/// the work rather than after it, but not emptied: an earlier file stays as it was until
/// [`OutputFile::replace`] puts the new contents in its place, whole (a new file beside it,
/// flushed to the disk, renamed over it), so that a reader, or a program killed while it
/// writes, never meets half a file. A file this opening made is taken away again if nothing
/// went into it (an empty results table or map would read as a broken one).
pub struct OutputFile {
    path: PathBuf,
    /// Where a new version is written before it is renamed over `path`.
    part: PathBuf,
    /// What the file is, for errors: "the map", "the results".
    what: String,
    /// This opening made the file, and nothing has gone into it yet.
    fresh: AtomicBool,
}

impl OutputFile {
    /// Checks that `path` can be written, without emptying it, and that a file can be made
    /// beside it; `what` names it in errors ("the map").
    pub fn open(path: &Path, what: &str) -> Result<OutputFile> {
        let shown = path.display();
        if path.is_dir() {
            bail!("cannot write {what} to {shown}: a directory is there");
        }
        let fresh = !path.exists();
        std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .with_context(|| format!("cannot write {what} to {shown}"))?;
        let mut part = path.as_os_str().to_owned();
        part.push(".part");
        let file = OutputFile {
            path: path.to_path_buf(),
            part: PathBuf::from(part),
            what: what.to_string(),
            fresh: AtomicBool::new(fresh),
        };
        std::fs::File::create(&file.part)
            .and_then(|_| std::fs::remove_file(&file.part))
            .with_context(|| {
                format!("cannot write {what} to {shown}: no new file can be made beside it")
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
        self.fresh.store(false, Ordering::SeqCst);
        Ok(())
    }
}

impl Drop for OutputFile {
    fn drop(&mut self) {
        if *self.fresh.get_mut() {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}
