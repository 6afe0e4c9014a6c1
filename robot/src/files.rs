//! Reading the files a user names (maps, worlds, configurations, keys, missions) with bounds:
//! regular files only, of a limited size, with errors that name the file.

use anyhow::{bail, Context, Result};
use std::path::Path;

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
