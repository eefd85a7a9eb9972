//! Following a growing JSON-lines file: each [`LineTail::poll`](crate::tail::LineTail::poll) returns the complete lines
//! appended since the last call, with their line numbers; an incomplete last line is held back
//! until its newline arrives. `rounds.jsonl` and `frames.jsonl` are both read this way.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Following the file failed.
#[derive(Debug, thiserror::Error)]
pub enum TailError {
    /// The file could not be opened or read.
    #[error("cannot read {path}")]
    Io {
        /// The followed file (`rounds.jsonl` or `frames.jsonl` of the run folder).
        path: PathBuf,
        /// Why opening, seeking or reading it failed (a file that does not exist yet is no error).
        #[source]
        source: std::io::Error,
    },
    /// The file became shorter than what was already read.
    #[error(
        "{path} shrank from {read} to {len} bytes while being followed (a new run in the same folder?)"
    )]
    Truncated {
        /// The followed file.
        path: PathBuf,
        /// Bytes read so far.
        read: u64,
        /// The file's length when the shrink was seen, bytes.
        len: u64,
    },
}

/// How far one followed file has been read: byte offset, held-back partial line, line count.
#[derive(Debug)]
pub struct LineTail {
    path: PathBuf,
    file: Option<File>,
    offset: u64,
    pending: Vec<u8>,
    line: u64,
}

impl LineTail {
    /// Follows `path` (which may not exist yet).
    pub fn new(path: PathBuf) -> Self {
        Self {
            path,
            file: None,
            offset: 0,
            pending: Vec::new(),
            line: 0,
        }
    }

    /// The path given to [`LineTail::new`].
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes of an incomplete last line held back.
    pub fn pending_bytes(&self) -> usize {
        self.pending.len()
    }

    /// The complete, non-empty lines appended since the last call, each with its line number
    /// (from 1). None while the file does not exist.
    pub fn poll(&mut self) -> Result<Vec<(u64, Vec<u8>)>, TailError> {
        let io = |source| TailError::Io {
            path: self.path.clone(),
            source,
        };
        if self.file.is_none() {
            match File::open(&self.path) {
                Ok(f) => self.file = Some(f),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
                Err(e) => return Err(io(e)),
            }
        }
        let Some(file) = self.file.as_mut() else {
            return Ok(Vec::new());
        };
        let len = file.metadata().map_err(io)?.len();
        if len < self.offset {
            return Err(TailError::Truncated {
                path: self.path.clone(),
                read: self.offset,
                len,
            });
        }
        if len == self.offset {
            return Ok(Vec::new());
        }
        file.seek(SeekFrom::Start(self.offset)).map_err(io)?;
        let mut buf = Vec::with_capacity((len - self.offset) as usize);
        file.take(len - self.offset)
            .read_to_end(&mut buf)
            .map_err(io)?;
        self.offset += buf.len() as u64;
        self.pending.extend_from_slice(&buf);
        let Some(last_nl) = self.pending.iter().rposition(|b| *b == b'\n') else {
            return Ok(Vec::new());
        };
        let complete: Vec<u8> = self.pending.drain(..=last_nl).collect();
        let mut out = Vec::new();
        for raw in complete.split(|b| *b == b'\n') {
            if raw.is_empty() {
                continue;
            }
            self.line += 1;
            out.push((self.line, raw.to_vec()));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn only_complete_lines_are_returned_and_a_partial_line_waits_for_its_newline() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("x.jsonl");
        let mut tail = LineTail::new(path.clone());
        assert!(tail.poll().expect("missing file is no error").is_empty());
        let mut f = File::create(&path).expect("create");
        f.write_all(b"{\"a\":1}\n{\"a\":").expect("write");
        let got = tail.poll().expect("poll");
        assert_eq!(got, vec![(1, b"{\"a\":1}".to_vec())]);
        assert_eq!(tail.pending_bytes(), 5);
        f.write_all(b"2}\n\n{\"a\":3}\n").expect("write");
        let got = tail.poll().expect("poll");
        assert_eq!(
            got,
            vec![(2, b"{\"a\":2}".to_vec()), (3, b"{\"a\":3}".to_vec())]
        );
        assert!(tail.poll().expect("poll").is_empty());
    }

    #[test]
    fn a_file_that_shrinks_is_reported_as_truncated() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("x.jsonl");
        std::fs::write(&path, "1\n2\n").expect("write");
        let mut tail = LineTail::new(path.clone());
        assert_eq!(tail.poll().expect("poll").len(), 2);
        std::fs::write(&path, "1\n").expect("rewrite");
        match tail.poll() {
            Err(TailError::Truncated {
                read: 4, len: 2, ..
            }) => {}
            other => panic!("expected Truncated, got {other:?}"),
        }
    }
}
