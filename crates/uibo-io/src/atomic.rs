//! Files that appear whole or not at all: written under a temporary name in the same folder,
//! flushed and fsynced, then renamed into place; dropped before [`AtomicFile::commit`], the
//! temporary is removed. Every file uibo writes goes through [`AtomicFile`], so an interrupted
//! run never leaves a file that looks complete.

use std::fs::{self, File};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Context, Error, Result};

/// The temporary name a file is written under before it is renamed into place:
/// `.<name>.tmp-<pid>` beside it. Results folders clear leftovers of this form when they are
/// prepared again.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// A file being written atomically: [`Write`] and [`Seek`] go to the temporary (buffered);
/// [`commit`](Self::commit) flushes, fsyncs and renames it to its final path. Dropping it
/// uncommitted removes the temporary, so an error on the way leaves nothing behind.
#[derive(Debug)]
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Creates the temporary of `path` (truncating a leftover of the same process).
    pub fn create(path: &Path) -> Result<Self> {
        let tmp = temporary_path(path);
        let file = File::create(&tmp).io_context("cannot create", &tmp)?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(BufWriter::new(file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The temporary path being written.
    pub fn temporary(&self) -> &Path {
        &self.tmp
    }

    fn inner(&mut self) -> io::Result<&mut BufWriter<File>> {
        self.file
            .as_mut()
            .ok_or_else(|| io::Error::other("atomic file already committed"))
    }

    /// Flushes and fsyncs the temporary, then renames it to the final path.
    pub fn commit(mut self) -> Result<()> {
        let Some(w) = self.file.take() else {
            return Ok(());
        };
        let file = w
            .into_inner()
            .map_err(|e| e.into_error())
            .io_context("cannot flush", &self.tmp)?;
        file.sync_all().io_context("cannot sync", &self.tmp)?;
        drop(file);
        fs::rename(&self.tmp, &self.path).io_context(
            &format!("cannot rename {} to", self.tmp.display()),
            &self.path,
        )?;
        // renamed: nothing left for Drop to clean up
        self.tmp = PathBuf::new();
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.inner()?.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner()?.flush()
    }
}

impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.inner()?.seek(pos)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            self.file.take();
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// Writes a file atomically with `write` filling it (an I/O error of `write` is reported as
/// `writing PATH`).
pub fn write_atomic(path: &Path, write: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    let mut file = AtomicFile::create(path)?;
    write(&mut file)?;
    file.commit()
}

/// As [`write_atomic`] for a `write` whose only errors are I/O errors.
pub fn write_atomic_io(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<()> {
    write_atomic(path, |w| write(w).io_context("writing", path))
}

/// Writes `text` to `path` atomically.
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    write_atomic_io(path, |w| w.write_all(text.as_bytes()))
}

/// Links `from` to `to` (or copies it where links are impossible: the copy is fsynced before
/// it is renamed into place), atomically.
pub fn link_or_copy(from: &Path, to: &Path) -> Result<()> {
    let tmp = temporary_path(to);
    let _ = fs::remove_file(&tmp);
    if fs::hard_link(from, &tmp).is_err() {
        let copied = fs::copy(from, &tmp)
            .and_then(|_| File::open(&tmp))
            .and_then(|f| f.sync_all());
        if let Err(e) = copied {
            let _ = fs::remove_file(&tmp);
            return Err(Error::io(format!("copying {} to", from.display()), &tmp, e));
        }
    }
    fs::rename(&tmp, to).io_context(&format!("renaming {} to", tmp.display()), to)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_committed_file_appears_whole_and_a_dropped_one_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.txt");
        let mut f = AtomicFile::create(&path).unwrap();
        f.write_all(b"hello").unwrap();
        assert!(!path.exists(), "nothing at the final path before commit");
        assert!(f.temporary().exists());
        f.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"hello");
        let mut g = AtomicFile::create(&dir.path().join("b.txt")).unwrap();
        g.write_all(b"partial").unwrap();
        let tmp = g.temporary().to_path_buf();
        drop(g);
        assert!(!tmp.exists() && !dir.path().join("b.txt").exists());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1, "only a.txt");
    }

    #[test]
    fn seeking_back_rewrites_the_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.bin");
        let mut f = AtomicFile::create(&path).unwrap();
        f.write_all(b"abcdef").unwrap();
        f.seek(SeekFrom::Start(1)).unwrap();
        f.write_all(b"XY").unwrap();
        f.commit().unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"aXYdef");
    }
}
