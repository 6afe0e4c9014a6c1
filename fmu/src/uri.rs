//! Resource locations: the `file:` URIs importers pass to `fmi2Instantiate`, made into paths.

use std::path::PathBuf;

/// Why a resource location is not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UriError {
    /// Not a `file:` URI.
    #[error("resource location {0:?} is not a file: URI")]
    NotFile(String),
    /// A host other than empty or `localhost`, where a path cannot name a file server.
    #[error("resource location {0:?} names a remote host")]
    RemoteHost(String),
    /// A `%` not followed by two hex digits, or bytes that are not UTF-8.
    #[error("resource location {0:?} has a bad percent escape")]
    BadEscape(String),
}

/// The directory named by `uri`: `file:/p`, `file:///p` and `file://localhost/p`, with
/// percent escapes decoded. On Windows a drive letter's path loses the slash before it, as
/// importers there write `file:///C:/dir` for `C:/dir`, and a host is a file server:
/// `file://server/share/dir` is the UNC path `//server/share/dir` (RFC 8089, as Python's
/// `as_uri()` writes a path on a network share).
pub fn resource_dir(uri: &str) -> Result<PathBuf, UriError> {
    resource_path(uri, cfg!(windows)).map(PathBuf::from)
}

/// The path of [`resource_dir`] as text, for Windows paths (`windows`) or POSIX ones.
fn resource_path(uri: &str, windows: bool) -> Result<String, UriError> {
    let rest = uri
        .strip_prefix("file:")
        .ok_or_else(|| UriError::NotFile(uri.to_string()))?;
    let mut server = None;
    let path = if let Some(auth) = rest.strip_prefix("//") {
        let (host, path) = match auth.find('/') {
            Some(i) => auth.split_at(i),
            None => (auth, ""),
        };
        if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
            if !windows {
                return Err(UriError::RemoteHost(uri.to_string()));
            }
            server = Some(host);
        }
        path
    } else {
        rest
    };
    // A server's path starts with its share: `file://server` names no folder.
    if !path.starts_with('/') || server.is_some() && path.len() < 2 {
        return Err(UriError::NotFile(uri.to_string()));
    }
    let bad = || UriError::BadEscape(uri.to_string());
    let path = percent_decode(path).ok_or_else(bad)?;
    if let Some(host) = server {
        return Ok(format!("//{}{path}", percent_decode(host).ok_or_else(bad)?));
    }
    Ok(match path.as_bytes() {
        // `/C:/dir` or `/C:` (RFC 8089's form of a drive letter), also as `/C|/dir`.
        [b'/', d, b':' | b'|', rest @ ..]
            if windows && d.is_ascii_alphabetic() && rest.first().is_none_or(|&c| c == b'/') =>
        {
            format!("{}:{}", *d as char, &path[3..])
        }
        _ => path,
    })
}

fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(uri: &str, expected: Result<&str, ()>) {
        check_on(uri, false, expected);
    }

    fn check_on(uri: &str, windows: bool, expected: Result<&str, ()>) {
        let got = resource_path(uri, windows);
        match expected {
            Ok(p) => assert_eq!(got.as_deref(), Ok(p), "{uri}"),
            Err(()) => assert!(got.is_err(), "{uri} gave {got:?}"),
        }
    }

    #[test]
    fn drive_letters_on_windows() {
        // fmpy on Windows passes `Path.as_uri()`: file:///C:/Users/...
        check_on(
            "file:///C:/Users/a%20b/fmu/resources",
            true,
            Ok("C:/Users/a b/fmu/resources"),
        );
        check_on("file:/D:/fmu/", true, Ok("D:/fmu/"));
        check_on("file://localhost/c:/fmu", true, Ok("c:/fmu"));
        check_on("file:///C|/fmu", true, Ok("C:/fmu"));
        check_on("file:///C:", true, Ok("C:"));
        // Not a drive letter: kept as it is.
        check_on("file:///C:x/fmu", true, Ok("/C:x/fmu"));
        check_on("file:///CD:/fmu", true, Ok("/CD:/fmu"));
        check_on("file:///tmp/fmu", true, Ok("/tmp/fmu"));
        // A POSIX path that looks like one stays what it is.
        check_on("file:///C:/fmu", false, Ok("/C:/fmu"));
        // A file server's share, as Python's as_uri() writes \\server\share\fmu.
        check_on(
            "file://server/share/a%20b/resources",
            true,
            Ok("//server/share/a b/resources"),
        );
        check_on("file:////server/share/fmu", true, Ok("//server/share/fmu"));
        check_on("file://server", true, Err(()));
        check_on("file://server/", true, Err(()));
        check_on("file://ser%zzver/share", true, Err(()));
        assert_eq!(
            resource_dir("file:///C:/fmu").unwrap(),
            PathBuf::from(if cfg!(windows) { "C:/fmu" } else { "/C:/fmu" })
        );
    }

    #[test]
    fn file_uris_in_their_forms() {
        check("file:///tmp/fmu/resources", Ok("/tmp/fmu/resources"));
        check("file:/tmp/fmu/resources/", Ok("/tmp/fmu/resources/"));
        check("file://localhost/tmp/x", Ok("/tmp/x"));
        check("file:///tmp/a%20b/%C3%A9", Ok("/tmp/a b/é"));
        check("file:///C:/fmu", Ok("/C:/fmu"));
    }

    #[test]
    fn bad_uris_are_errors() {
        check("http://example.org/x", Err(()));
        check("/tmp/x", Err(()));
        check("file://server/share", Err(()));
        check("file:///tmp/%zz", Err(()));
        check("file:///tmp/%4", Err(()));
        check("file:///tmp/%ff", Err(()));
        check("file:relative", Err(()));
    }
}
