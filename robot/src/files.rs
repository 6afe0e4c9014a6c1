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

/// Which file a path names, to tell two paths of one file apart from two files: the device and
/// the inode of a file that exists (through links, `./a` and `a` alike), or its folder's real
/// path and its name for one that does not yet.
#[derive(Debug, Clone, PartialEq, Eq)]
enum FileId {
    #[cfg(unix)]
    Inode(u64, u64),
    Path(PathBuf),
}

impl FileId {
    fn of(path: &Path) -> Option<FileId> {
        match std::fs::metadata(path) {
            #[cfg(unix)]
            Ok(m) => {
                use std::os::unix::fs::MetadataExt;
                Some(FileId::Inode(m.dev(), m.ino()))
            }
            #[cfg(not(unix))]
            Ok(_) => std::fs::canonicalize(path).ok().map(FileId::Path),
            Err(_) => {
                let name = path.file_name()?;
                let dir = match path.parent() {
                    Some(d) if !d.as_os_str().is_empty() => d,
                    _ => Path::new("."),
                };
                Some(FileId::Path(std::fs::canonicalize(dir).ok()?.join(name)))
            }
        }
    }
}

/// The files this process has read, with what they are ("configuration file"), so that an
/// output naming one is refused before the work: `robot sim --log cfg.toml --config cfg.toml`
/// replaced the configuration with the log.
static INPUTS_READ: std::sync::Mutex<Vec<(FileId, String)>> = std::sync::Mutex::new(Vec::new());

fn note_input(id: FileId, what: &str) {
    if let Ok(mut seen) = INPUTS_READ.lock() {
        if !seen.iter().any(|(i, _)| *i == id) {
            seen.push((id, what.to_string()));
        }
    }
}

/// What this process read at `id`, if it read the file.
fn input_at(id: &FileId) -> Option<String> {
    let seen = INPUTS_READ.lock().ok()?;
    seen.iter()
        .find(|(i, _)| i == id)
        .map(|(_, what)| what.clone())
}

/// The bytes of the regular file at `path`, of at most `max` bytes; `what` names it in the
/// error. A device, a pipe or a directory is refused before anything is read from it.
pub fn read_file(path: &Path, what: &str, max: u64) -> Result<Vec<u8>> {
    let shown = path.display();
    let meta = std::fs::metadata(path).with_context(|| format!("cannot read {what} {shown}"))?;
    if !meta.is_file() {
        bail!("cannot read {what} {shown}: not a regular file");
    }
    if let Some(id) = FileId::of(path) {
        note_input(id, what);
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

/// A file a command writes when it has something to put there (results, a map, a mission, a
/// log).
///
/// It is checked when the command starts, so that a path that cannot be written is said before
/// the work rather than after it, but nothing is made or emptied there: an earlier file stays as
/// it was until [`OutputFile::replace`] (or [`OutputFile::begin`] and [`Replacement::commit`])
/// puts the new contents in its place, whole (a new file beside it, flushed to the disk, given
/// the old file's permissions and renamed over it), so that a reader, or a program killed while
/// it writes, never meets half a file, and a run that writes nothing leaves nothing (an empty
/// results table or map would read as a broken one). A symbolic link is written through: the
/// file it names is replaced. What cannot be replaced, a device or a pipe (`/dev/stdout`), is
/// written straight into.
pub struct OutputFile {
    /// The path as the user gave it, for messages.
    path: PathBuf,
    /// How a new version gets there.
    how: Placing,
    /// What the file is, for errors: "the map", "the results".
    what: String,
    /// Which file it is, when it is one to replace (not a device or a pipe).
    id: Option<FileId>,
}

enum Placing {
    /// A regular file, or none yet: written to `part`, then renamed over `target` (the path,
    /// its symbolic links followed).
    Replaced { target: PathBuf, part: PathBuf },
    /// A device, a pipe or a socket: written into, as it comes.
    InPlace,
}

impl OutputFile {
    /// Checks that `path` can be written: an existing file opened for writing (not emptied),
    /// and a new file made and taken away again beside it; `what` names it in errors ("the
    /// map").
    ///
    /// A file this process has read ([`read_file`]) is refused by name: the output would
    /// replace it. Two outputs of one command are told apart by [`OutputFile::same_file`].
    pub fn open(path: &Path, what: &str) -> Result<OutputFile> {
        let shown = path.display();
        let cannot = || format!("cannot write {what} to {shown}");
        let id = FileId::of(path);
        if let Some(input) = id.as_ref().and_then(input_at) {
            bail!("{}: it is the {input} this command reads", cannot());
        }
        let how = match std::fs::metadata(path) {
            Ok(m) if m.is_dir() => bail!("cannot write {what} to {shown}: a directory is there"),
            Ok(m) if m.is_file() => {
                // A file the user made read-only stays theirs, although a rename could replace
                // it.
                std::fs::OpenOptions::new()
                    .write(true)
                    .open(path)
                    .with_context(cannot)?;
                let target = std::fs::canonicalize(path).with_context(cannot)?;
                let part = part_beside(&target);
                probe(&part)
                    .with_context(|| format!("{}: no new file can be made beside it", cannot()))?;
                Placing::Replaced { target, part }
            }
            // Opened only when written: a pipe's opening waits for its reader.
            Ok(_) => Placing::InPlace,
            // A symbolic link to nothing yet: the file is made where it points.
            Err(e)
                if e.kind() == std::io::ErrorKind::NotFound
                    && std::fs::symlink_metadata(path).is_ok() =>
            {
                Placing::InPlace
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                let part = part_beside(path);
                probe(&part).with_context(cannot)?;
                Placing::Replaced {
                    target: path.to_path_buf(),
                    part,
                }
            }
            Err(e) => return Err(e).with_context(cannot),
        };
        // Devices and pipes (`/dev/stdout` for two outputs) are no file to replace.
        let id = id.filter(|_| matches!(how, Placing::Replaced { .. }));
        Ok(OutputFile {
            path: path.to_path_buf(),
            how,
            what: what.to_string(),
            id,
        })
    }

    /// The file's path, as given.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether `other` names the same file, by another path or the same: one would replace the
    /// other's contents. Devices and pipes are not files to replace.
    pub fn same_file(&self, other: &OutputFile) -> bool {
        self.id.is_some() && self.id == other.id
    }

    /// Replaces what the file holds with `bytes`: written to a new file beside it, flushed to
    /// the disk, then renamed over it. Calls must not overlap.
    pub fn replace(&self, bytes: &[u8]) -> Result<()> {
        let mut r = self.begin()?;
        r.write_all(bytes).map_err(|e| self.write_error(e))?;
        r.commit()
    }

    /// Starts a new version of the file, written as it comes (a run's log): the bytes go to
    /// the new file beside it, and [`Replacement::commit`] puts it in place, whole; dropped
    /// before that, the new file is taken away and the file stays as it was. Replacements
    /// must not overlap.
    pub fn begin(&self) -> Result<Replacement<'_>> {
        let f = match &self.how {
            Placing::Replaced { target, part } => {
                let f = std::fs::File::create(part).map_err(|e| self.write_error(e))?;
                // The old file's permissions (not the default ones) on its new version.
                if let Ok(m) = std::fs::metadata(target) {
                    let _ = f.set_permissions(m.permissions());
                }
                f
            }
            Placing::InPlace => {
                std::fs::File::create(&self.path).map_err(|e| self.write_error(e))?
            }
        };
        Ok(Replacement {
            file: self,
            w: Some(std::io::BufWriter::new(f)),
        })
    }

    /// The error of a write `e` into the file: [`OutputClosed`] when the file is a pipe whose
    /// reader went away, else `e` with the file named.
    pub fn write_error(&self, e: std::io::Error) -> anyhow::Error {
        if matches!(self.how, Placing::InPlace) && e.kind() == std::io::ErrorKind::BrokenPipe {
            return anyhow::Error::new(OutputClosed {
                what: format!("{} to {}", self.what, self.path.display()),
            });
        }
        anyhow::Error::new(e).context(format!(
            "cannot write {} to {}",
            self.what,
            self.path.display()
        ))
    }
}

/// A write into a pipe whose reader went away (`robot bench --out /dev/stdout | head`): as
/// when a program's own output closes, nobody reads the rest, and the program ends quietly
/// with [`crate::console::CLOSED_OUTPUT_STATUS`] ([`output_closed`]).
#[derive(Debug)]
pub struct OutputClosed {
    what: String,
}

impl std::fmt::Display for OutputClosed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "the reader of {} went away", self.what)
    }
}

impl std::error::Error for OutputClosed {}

/// Whether `e` is, or was caused by, an [`OutputClosed`].
pub fn output_closed(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.is::<OutputClosed>())
}

/// `NAME.part` beside `path`.
fn part_beside(path: &Path) -> PathBuf {
    let mut part = path.as_os_str().to_owned();
    part.push(".part");
    PathBuf::from(part)
}

/// Whether a file can be made at `part` (made, then taken away again).
fn probe(part: &Path) -> std::io::Result<()> {
    std::fs::File::create(part).and_then(|_| std::fs::remove_file(part))
}

/// A new version of an [`OutputFile`] on its way ([`OutputFile::begin`]).
pub struct Replacement<'a> {
    file: &'a OutputFile,
    /// The new file, until it is committed.
    w: Option<std::io::BufWriter<std::fs::File>>,
}

impl Replacement<'_> {
    /// Flushes the new version to the disk and renames it over the file.
    pub fn commit(mut self) -> Result<()> {
        let out = self.file;
        let w = self.w.take().expect("a replacement is committed once");
        let flushed = w.into_inner().map_err(|e| e.into_error());
        let Placing::Replaced { target, part } = &out.how else {
            return flushed.map(|_| ()).map_err(|e| out.write_error(e));
        };
        let placed = flushed
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(part, target));
        if let Err(e) = placed {
            let _ = std::fs::remove_file(part);
            return Err(out.write_error(e));
        }
        // The rename on the disk too: the folder's entry.
        #[cfg(unix)]
        {
            let dir = match target.parent() {
                Some(d) if !d.as_os_str().is_empty() => d,
                _ => Path::new("."),
            };
            let _ = std::fs::File::open(dir).and_then(|d| d.sync_all());
        }
        Ok(())
    }
}

impl Write for Replacement<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.w {
            Some(w) => w.write(buf),
            None => Err(std::io::Error::other("the replacement was committed")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.w {
            Some(w) => w.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for Replacement<'_> {
    fn drop(&mut self) {
        if let (Some(_), Placing::Replaced { part, .. }) = (self.w.take(), &self.file.how) {
            let _ = std::fs::remove_file(part);
        }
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
    fn a_new_version_written_as_it_comes_is_in_place_only_once_committed() {
        let tmp = scratch("stream");
        let dir = &tmp.0;
        let path = dir.join("log.csv");
        std::fs::write(&path, b"the earlier log\n").unwrap();
        let out = OutputFile::open(&path, "the log").unwrap();
        let mut w = out.begin().unwrap();
        writeln!(w, "t,x").unwrap();
        w.flush().unwrap();
        // Not there yet, and dropped before it is: the earlier log stays, nothing beside it.
        assert_eq!(std::fs::read(&path).unwrap(), b"the earlier log\n");
        drop(w);
        assert_eq!(std::fs::read(&path).unwrap(), b"the earlier log\n");
        assert_eq!(names(dir), ["log.csv"]);
        let mut w = out.begin().unwrap();
        for k in 0..1000 {
            writeln!(w, "{k},0.5").unwrap();
        }
        w.commit().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 1000);
        assert!(text.starts_with("0,0.5\n") && text.ends_with("999,0.5\n"));
        assert_eq!(names(dir), ["log.csv"]);
    }

    #[cfg(unix)]
    #[test]
    fn a_link_is_written_through_a_file_keeps_its_permissions_and_a_device_is_written_into() {
        use std::os::unix::fs::{FileTypeExt, PermissionsExt};
        let tmp = scratch("link");
        let dir = &tmp.0;
        let real = dir.join("real.csv");
        std::fs::write(&real, b"old\n").unwrap();
        std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o640)).unwrap();
        let link = dir.join("link.csv");
        std::os::unix::fs::symlink("real.csv", &link).unwrap();
        OutputFile::open(&link, "the results")
            .unwrap()
            .replace(b"new\n")
            .unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read(&real).unwrap(), b"new\n");
        let mode = std::fs::metadata(&real).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640);
        assert_eq!(names(dir), ["link.csv", "real.csv"]);
        // A device is written into, never replaced by a file (as a user's `--out /dev/stdout`
        // wants), and its errors name it.
        OutputFile::open(Path::new("/dev/null"), "the results")
            .unwrap()
            .replace(b"anything\n")
            .unwrap();
        if cfg!(target_os = "linux") {
            let full = Path::new("/dev/full");
            let e = OutputFile::open(full, "the log")
                .unwrap()
                .replace(b"x")
                .unwrap_err();
            assert!(
                format!("{e:#}").starts_with("cannot write the log to /dev/full:"),
                "{e:#}"
            );
            assert!(std::fs::metadata(full)
                .unwrap()
                .file_type()
                .is_char_device());
        }
        assert!(std::fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device());
        assert!(!Path::new("/dev/null.part").exists());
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
