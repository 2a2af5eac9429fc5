//! The failure contract's writer: outputs that never replace an input and never leave a
//! half-written file.
//!
//! Every command that writes files goes through [`Outputs`]:
//!
//! ```ignore
//! let out = Outputs::new(
//!     &[("--layout", &args.layout), ("--data", &args.data)],
//!     &[("-o", &args.output)],
//! )?; // refuses an output that is an input (or another output) before anything is written
//! let mut w = out.create(&args.output)?; // a temporary file beside the target
//! writeln!(w, "...").map_err(output::write_error(&args.output))?;
//! w.commit()?; // flushed, synced and renamed over the target only now
//! ```
//!
//! * **Atomic.** [`Outputs::create`] opens a temporary file in the target's folder; only
//!   [`Output::commit`] renames it into place. A run that fails with an error drops the
//!   [`Output`], which deletes the temporary file: an earlier good file at the target is left
//!   untouched. A run that ends without unwinding (Ctrl-C, `SIGTERM`, `SIGHUP`, a panic, whose
//!   hook exits at once) runs no destructor, so every temporary file not yet committed is also
//!   kept in a list that [`remove_temporaries`] deletes from the signal handler and the panic
//!   hook (an interrupted `simulate` had left hidden `.data.csv.*.tmp` files of gigabytes).
//! * **Never an input.** [`Outputs::new`] resolves every input and output path and refuses an
//!   output that is the same file as an input: the same path after canonicalisation (`./x`,
//!   `x`, `dir/../x`, symbolic links), or, for files that exist, the same device and inode
//!   (hard links, bind mounts, case-insensitive file systems). Two outputs naming the same file
//!   are refused too. The refusal is one sentence and exit code 2.
//! * A target that is a symbolic link keeps its link: the file it points to is replaced. A new
//!   file gets the usual permissions (0666 less the umask); a replaced file keeps its own.
//! * **Durable, without waiting at the end.** The commit syncs the file before the rename (a
//!   crash just after it cannot leave an empty file in place of a good one). A large output
//!   has the disk's write-back started while it is still being written ([`WriteBehind`]: a
//!   helper thread syncs what was written every [`WRITE_BEHIND`] bytes), so the final sync
//!   waits only for the tail.
//! * A target that is not a regular file (`/dev/null`, `/dev/stdout`, a FIFO) is written in
//!   place: there is nothing to protect, and a rename would replace the device node.

use std::io::{self, BufWriter, Write};
use std::path::{Component, Path, PathBuf};
use std::sync::{Mutex, TryLockError};

use crate::error::{CliError, CliResult, bad_input, failure};

/// Where a path leads: its resolved location and, when it exists, the file's identity.
#[derive(Debug, Clone)]
struct Resolved {
    /// The flag that named it (`--data`, `-o`), for the message.
    flag: String,
    /// The path as the user gave it, for the message.
    given: PathBuf,
    /// Absolute, with symbolic links and `.`/`..` resolved as far as the path exists.
    location: PathBuf,
    /// Device and inode of an existing file.
    id: Option<FileId>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FileId {
    dev: u64,
    ino: u64,
}

#[cfg(unix)]
fn file_id(meta: &std::fs::Metadata) -> Option<FileId> {
    use std::os::unix::fs::MetadataExt;
    Some(FileId {
        dev: meta.dev(),
        ino: meta.ino(),
    })
}

#[cfg(not(unix))]
fn file_id(_meta: &std::fs::Metadata) -> Option<FileId> {
    None
}

/// Resolves `path` as far as it exists: the canonical form of the longest existing ancestor,
/// with the remaining components appended (`..` applied lexically to them).
fn locate(path: &Path) -> PathBuf {
    if let Ok(c) = std::fs::canonicalize(path) {
        return c;
    }
    let absolute = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(path))
            .unwrap_or_else(|_| path.to_path_buf())
    };
    // Walk up to an ancestor that exists, canonicalise it, then re-append the rest.
    let mut rest = Vec::new();
    let mut base = absolute.as_path();
    let canonical_base = loop {
        match base.parent() {
            Some(parent) => {
                if let Some(name) = base.file_name() {
                    rest.push(name.to_os_string());
                } else {
                    rest.push(base.as_os_str().to_os_string());
                }
                base = parent;
                if let Ok(c) = std::fs::canonicalize(base) {
                    break c;
                }
            }
            None => break base.to_path_buf(),
        }
    };
    let mut out = canonical_base;
    for part in rest.iter().rev() {
        for comp in Path::new(part).components() {
            match comp {
                Component::ParentDir => {
                    out.pop();
                }
                Component::CurDir => {}
                c => out.push(c.as_os_str()),
            }
        }
    }
    out
}

fn resolve(flag: &str, path: &Path) -> Resolved {
    let id = std::fs::metadata(path).ok().and_then(|m| file_id(&m));
    Resolved {
        flag: flag.to_string(),
        given: path.to_path_buf(),
        location: locate(path),
        id,
    }
}

fn same_file(a: &Resolved, b: &Resolved) -> bool {
    a.location == b.location || matches!((a.id, b.id), (Some(x), Some(y)) if x == y)
}

/// The outputs of one run, checked against its inputs (see the module doc).
#[derive(Debug, Default)]
pub struct Outputs {
    inputs: Vec<Resolved>,
}

impl Outputs {
    /// Checks every output against every input and against the other outputs, before
    /// anything is written. `inputs` and `outputs` are `(flag, path)` pairs; the flag names
    /// the path in the message (`"-o d.csv is the same file as --data d.csv: ..."`).
    ///
    /// # Errors
    /// Exit code 2 when an output resolves to an input or to another output, or is a directory.
    pub fn new(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> CliResult<Self> {
        let inputs: Vec<Resolved> = inputs.iter().map(|(f, p)| resolve(f, p)).collect();
        let this = Outputs { inputs };
        let mut seen: Vec<Resolved> = Vec::new();
        for (flag, path) in outputs {
            let o = this.check(flag, path)?;
            if let Some(prev) = seen.iter().find(|s| same_file(s, &o)) {
                return Err(bad_input(format!(
                    "{} {} and {} {} are the same file: give each output its own path",
                    prev.flag,
                    prev.given.display(),
                    o.flag,
                    o.given.display()
                )));
            }
            seen.push(o);
        }
        Ok(this)
    }

    /// A run without input files (`demo`, `paper`): outputs are only written atomically.
    pub fn none() -> Self {
        Outputs::default()
    }

    fn check(&self, flag: &str, path: &Path) -> CliResult<Resolved> {
        let o = resolve(flag, path);
        if let Some(i) = self.inputs.iter().find(|i| same_file(i, &o)) {
            return Err(bad_input(format!(
                "{} {} is the same file as {} {}: refusing to overwrite an input, write the \
                 output elsewhere",
                o.flag,
                o.given.display(),
                i.flag,
                i.given.display()
            )));
        }
        if path.is_dir() {
            return Err(bad_input(format!(
                "{} {} is a directory, not a file",
                o.flag,
                o.given.display()
            )));
        }
        Ok(o)
    }

    /// Opens a temporary file beside `path`; [`Output::commit`] renames it over `path`.
    ///
    /// # Errors
    /// Exit code 2 when `path` is an input (a path not declared to [`Outputs::new`] is checked
    /// here too), a directory, or its folder cannot hold a new file (missing, not writable).
    pub fn create(&self, path: &Path) -> CliResult<Output> {
        let o = self.check("output", path)?;
        // A device, FIFO or socket (`/dev/null`, `/dev/stdout`, a pipe) is written directly:
        // there is no earlier file to protect, and renaming over it would replace the device.
        if let Ok(meta) = std::fs::metadata(path)
            && !meta.is_file()
        {
            let file = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(|e| {
                    bad_input(format!("cannot open {}: {}", path.display(), io_reason(&e)))
                })?;
            return Ok(Output {
                file: Some(Sink::Direct(BufWriter::new(file))),
                target: path.to_path_buf(),
                shown: path.to_path_buf(),
                temporary: None,
            });
        }
        // Write beside the file a symbolic link points to, so the rename replaces that file
        // and keeps the link.
        let target = if o.id.is_some() {
            o.location.clone()
        } else {
            path.to_path_buf()
        };
        let dir = match target.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "output".to_string());
        let prefix = format!(".{name}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(".tmp");
        #[cfg(unix)]
        let perms = {
            use std::os::unix::fs::PermissionsExt;
            match std::fs::metadata(&target) {
                Ok(m) => m.permissions(),
                Err(_) => std::fs::Permissions::from_mode(0o666),
            }
        };
        #[cfg(unix)]
        builder.permissions(perms);
        let tmp = builder.tempfile_in(&dir).map_err(|e| {
            bad_input(format!(
                "cannot create {}: {}",
                path.display(),
                io_reason(&e)
            ))
        })?;
        let temporary = tmp.path().to_path_buf();
        live(|files| files.push(temporary.clone()));
        Ok(Output {
            file: Some(Sink::Temporary(BufWriter::new(WriteBehind::new(tmp)))),
            target,
            shown: path.to_path_buf(),
            temporary: Some(temporary),
        })
    }
}

/// The error of a failed write to `path` (exit code 1), for `map_err`.
pub fn write_error(path: &Path) -> impl Fn(io::Error) -> CliError + use<> {
    let shown = path.to_path_buf();
    move |e| {
        failure(format!(
            "cannot write {}: {}",
            shown.display(),
            io_reason(&e)
        ))
    }
}

/// An `io::Error` as the end of a sentence (no trailing "(os error N)" noise kept apart).
fn io_reason(e: &io::Error) -> String {
    // The reason alone: the temporary file's error appends its own path (`… at path
    // "dir/.x.csv.LCju6R.tmp"`, tempfile's `PathError`, which keeps the system error out of
    // reach of `source`), a name the user never asked for.
    let s = e.to_string();
    let s = s.find(" at path \"").map_or(s.as_str(), |at| &s[..at]);
    s.trim_end_matches('.').to_string()
}

/// One output being written: a temporary file until [`Output::commit`].
#[derive(Debug)]
pub struct Output {
    file: Option<Sink>,
    target: PathBuf,
    shown: PathBuf,
    /// The temporary file, while it is in [`LIVE`].
    temporary: Option<PathBuf>,
}

/// The temporary files of the outputs created and not yet committed or dropped.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// `f` on the list of live temporary files (a poisoned lock is still the list).
fn live(f: impl FnOnce(&mut Vec<PathBuf>)) {
    let mut files = LIVE.lock().unwrap_or_else(|p| p.into_inner());
    f(&mut files);
}

/// Deletes the temporary file of every output not yet committed: for a run that ends without
/// unwinding (the signal handler, the panic hook), where no [`Output`] is dropped. Does not
/// wait for the list: a panic while it is held (in this thread) leaves the files, rather than
/// deadlocking the hook.
pub fn remove_temporaries() {
    let files = match LIVE.try_lock() {
        Ok(files) => files,
        Err(TryLockError::Poisoned(p)) => p.into_inner(),
        Err(TryLockError::WouldBlock) => return,
    };
    for f in files.iter() {
        let _ = std::fs::remove_file(f);
    }
}

impl Drop for Output {
    fn drop(&mut self) {
        // Also at the end of `commit`, after the rename (the path is gone then); otherwise the
        // temporary file's own drop, after this, deletes it.
        if let Some(t) = self.temporary.take() {
            live(|files| files.retain(|f| *f != t));
        }
    }
}

/// Bytes of a temporary output between two background syncs.
pub const WRITE_BEHIND: u64 = 2 << 20;

/// A temporary file whose write-back to disk starts while it is written: every
/// [`WRITE_BEHIND`] bytes a helper thread (started with the first such block) syncs the file's
/// data so far, on its own handle, so the writer does not wait for it. The syncs are
/// advisory: their errors are ignored, and the commit's own sync reports any failure.
#[derive(Debug)]
struct WriteBehind {
    tmp: tempfile::NamedTempFile,
    since: u64,
    syncer: Option<(std::sync::mpsc::SyncSender<()>, std::thread::JoinHandle<()>)>,
}

impl WriteBehind {
    fn new(tmp: tempfile::NamedTempFile) -> Self {
        Self {
            tmp,
            since: 0,
            syncer: None,
        }
    }

    fn kick(&mut self) {
        if self.syncer.is_none() {
            let Ok(file) = self.tmp.as_file().try_clone() else {
                return;
            };
            // One request waits at most: a sync that is due while one runs is merged with it.
            let (tx, rx) = std::sync::mpsc::sync_channel::<()>(1);
            let Ok(handle) = std::thread::Builder::new()
                .name("write-behind".into())
                .spawn(move || {
                    for () in rx {
                        let _ = file.sync_data();
                    }
                })
            else {
                return;
            };
            self.syncer = Some((tx, handle));
        }
        if let Some((tx, _)) = &self.syncer {
            let _ = tx.try_send(());
        }
    }

    /// Stops the helper (waiting for a sync in progress) and returns the file.
    fn finish(mut self) -> tempfile::NamedTempFile {
        if let Some((tx, handle)) = self.syncer.take() {
            drop(tx);
            let _ = handle.join();
        }
        self.tmp
    }
}

impl Write for WriteBehind {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.tmp.write(buf)?;
        self.since += n as u64;
        if self.since >= WRITE_BEHIND {
            self.since = 0;
            self.kick();
        }
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.tmp.flush()
    }
}

/// Where an [`Output`]'s bytes go.
#[derive(Debug)]
enum Sink {
    /// A temporary file beside the target, renamed over it on commit.
    Temporary(BufWriter<WriteBehind>),
    /// A device, FIFO or socket, written in place.
    Direct(BufWriter<std::fs::File>),
}

impl Output {
    /// Flushes, syncs and renames the temporary file over the target.
    ///
    /// # Errors
    /// Exit code 1 when the data cannot be written out or the rename fails; the target is then
    /// unchanged and the temporary file removed.
    pub fn commit(mut self) -> CliResult {
        let err = write_error(&self.shown);
        match self.file.take().expect("an Output is committed once") {
            Sink::Temporary(file) => {
                let tmp = file.into_inner().map_err(|e| err(e.into_error()))?.finish();
                tmp.as_file().sync_all().map_err(&err)?;
                tmp.persist(&self.target).map_err(|e| err(e.error))?;
            }
            Sink::Direct(mut file) => file.flush().map_err(&err)?,
        }
        Ok(())
    }

    fn inner(&mut self) -> &mut dyn Write {
        match self
            .file
            .as_mut()
            .expect("an Output is not used after commit")
        {
            Sink::Temporary(w) => w,
            Sink::Direct(w) => w,
        }
    }
}

impl Write for Output {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.inner().write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.inner().write_all(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner().flush()
    }
}

/// Writes `bytes` to `path` atomically (for outputs built in memory: layouts, plots).
///
/// # Errors
/// As [`Outputs::create`] and [`Output::commit`].
pub fn write_all(out: &Outputs, path: &Path, bytes: &[u8]) -> CliResult {
    let mut w = out.create(path)?;
    w.write_all(bytes).map_err(write_error(path))?;
    w.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &Path) -> &Path {
        s
    }

    #[test]
    fn refuses_an_output_that_is_an_input_in_any_spelling() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("d.csv");
        std::fs::write(&data, "t,a\n0,1\n").unwrap();
        let sub = dir.path().join("sub");
        std::fs::create_dir(&sub).unwrap();
        let hard = dir.path().join("hard.csv");
        std::fs::hard_link(&data, &hard).unwrap();
        let spellings = [
            data.clone(),
            dir.path().join(".").join("d.csv"),
            sub.join("..").join("d.csv"),
            hard.clone(),
        ];
        for s in &spellings {
            let e = Outputs::new(&[("--data", p(&data))], &[("-o", p(s))]).unwrap_err();
            assert_eq!(e.code, 2, "{}", s.display());
            assert!(e.message.contains("same file as --data"), "{}", e.message);
            assert!(!e.message.contains('\n'));
        }
        #[cfg(unix)]
        {
            let link = dir.path().join("link.csv");
            std::os::unix::fs::symlink(&data, &link).unwrap();
            assert!(Outputs::new(&[("--data", p(&data))], &[("-o", p(&link))]).is_err());
            // The input given through the link, the output as the file itself.
            assert!(Outputs::new(&[("--data", p(&link))], &[("-o", p(&data))]).is_err());
        }
        assert_eq!(std::fs::read_to_string(&data).unwrap(), "t,a\n0,1\n");
        // Two outputs naming one file.
        let m = dir.path().join("m.csv");
        let e = Outputs::new(
            &[],
            &[("--motion", p(&m)), ("--data", p(&sub.join("../m.csv")))],
        )
        .unwrap_err();
        assert!(e.message.contains("are the same file"), "{}", e.message);
        // A directory is not an output.
        assert!(Outputs::new(&[], &[("-o", p(&sub))]).is_err());
    }

    #[test]
    fn a_failed_run_leaves_the_earlier_file_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.csv");
        std::fs::write(&target, "good").unwrap();
        let out = Outputs::none();
        {
            let mut w = out.create(&target).unwrap();
            w.write_all(b"half a fil").unwrap();
            // dropped without commit: the run failed
        }
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "good");
        let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "the temporary file is removed");
        let mut w = out.create(&target).unwrap();
        w.write_all(b"new").unwrap();
        w.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_large_output_synced_behind_is_committed_whole_or_not_at_all() {
        // Over three write-behind blocks, in odd-sized pieces: the helper thread syncs while
        // the rest is written; the committed file has every byte, and a run that fails after
        // the helper started still leaves the earlier file and no temporary file.
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("big.csv");
        std::fs::write(&target, "good").unwrap();
        let bytes: Vec<u8> = (0..(3 * WRITE_BEHIND + 12_345))
            .map(|k| b'a' + (k % 26) as u8)
            .collect();
        let out = Outputs::none();
        {
            let mut w = out.create(&target).unwrap();
            for piece in bytes[..bytes.len() / 2].chunks(100_003) {
                w.write_all(piece).unwrap();
            }
        }
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "good");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let mut w = out.create(&target).unwrap();
        for piece in bytes.chunks(65_537) {
            w.write_all(piece).unwrap();
        }
        w.commit().unwrap();
        assert!(std::fs::read(&target).unwrap() == bytes);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[cfg(unix)]
    #[test]
    fn a_device_is_written_in_place_not_replaced() {
        use std::os::unix::fs::FileTypeExt;
        let null = Path::new("/dev/null");
        write_all(&Outputs::none(), null, b"discarded").unwrap();
        assert!(
            std::fs::metadata(null)
                .unwrap()
                .file_type()
                .is_char_device()
        );
        let full = Path::new("/dev/full");
        if full.exists() {
            let e = write_all(&Outputs::none(), full, &[0u8; 1 << 16]).unwrap_err();
            assert_eq!(e.code, 1, "{}", e.message);
            assert!(
                std::fs::metadata(full)
                    .unwrap()
                    .file_type()
                    .is_char_device()
            );
        }
    }

    #[test]
    fn a_missing_folder_is_bad_input() {
        let dir = tempfile::tempdir().unwrap();
        let e = Outputs::none()
            .create(&dir.path().join("no/such/dir/out.csv"))
            .unwrap_err();
        assert_eq!(e.code, 2);
        assert!(e.message.starts_with("cannot create"), "{}", e.message);
        // The reason is the system's, without the temporary file's name.
        assert!(
            e.message.contains("No such file or directory"),
            "{}",
            e.message
        );
        assert!(!e.message.contains("at path"), "{}", e.message);
    }

    #[cfg(unix)]
    #[test]
    fn a_symbolic_link_target_keeps_its_link_and_a_new_file_its_umask_mode() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real.csv");
        std::fs::write(&real, "old").unwrap();
        std::fs::set_permissions(&real, std::fs::Permissions::from_mode(0o640)).unwrap();
        let link = dir.path().join("link.csv");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_all(&Outputs::none(), &link, b"new").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read_to_string(&real).unwrap(), "new");
        let mode = std::fs::metadata(&real).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640);
        let fresh = dir.path().join("fresh.csv");
        write_all(&Outputs::none(), &fresh, b"x").unwrap();
        let mode = std::fs::metadata(&fresh).unwrap().permissions().mode() & 0o777;
        assert_ne!(mode & 0o044, 0, "not the temporary file's 0600: {mode:o}");
    }
}
