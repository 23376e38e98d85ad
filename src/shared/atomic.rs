//! Atomic file output: a failed write never leaves a partial file under the final name.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Writes a file through a temporary name in the same folder, then renames it, so
/// that a failure never leaves a partial file under the final name.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    use std::io::Write;
    let tmp = temporary_path(path);
    let _removed_if_stopped = super::isolate::remove_on_stop(&tmp);
    let result = (|| {
        refuse_if_stopping()?;
        let file = std::fs::File::create(&tmp)?;
        let mut writer = std::io::BufWriter::new(file);
        write(&mut writer)?;
        writer.flush()?;
        writer.get_ref().sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::output(path, e));
    }
    // A run stopped after this leaves none of its outputs.
    std::mem::forget(super::isolate::remove_on_stop(path));
    Ok(())
}

/// [`write_atomic`] for writers that create the file themselves by name (a C
/// library's): `write` gets the temporary path to create.
pub fn write_atomic_by_name(
    path: &Path,
    write: impl FnOnce(&Path) -> std::io::Result<()>,
) -> Result<()> {
    let tmp = temporary_path(path);
    let _removed_if_stopped = super::isolate::remove_on_stop(&tmp);
    let result = refuse_if_stopping()
        .and_then(|()| write(&tmp))
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::output(path, e));
    }
    std::mem::forget(super::isolate::remove_on_stop(path));
    Ok(())
}

/// No new file once the process is being stopped (see `isolate::stop`).
fn refuse_if_stopping() -> std::io::Result<()> {
    if super::isolate::stopping() {
        return Err(std::io::Error::other("the run is being stopped"));
    }
    Ok(())
}

/// Creates the output folder `dir` (and its parents) if it is not there; a run
/// stopped after this removes it again once its files are gone.
pub fn create_output_dir(dir: &Path) -> Result<()> {
    if dir.is_dir() {
        return Ok(());
    }
    // Registered before it exists: a stop in between must not leave it.
    std::mem::forget(super::isolate::remove_on_stop(dir));
    refuse_if_stopping().map_err(|e| Error::output(dir, e))?;
    std::fs::create_dir_all(dir).map_err(|e| Error::output(dir, e))?;
    Ok(())
}

/// `dir/.name.tmp-PID`, next to the final file.
pub(crate) fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Checks, before any work, that `path` can be written: its folder exists, is a
/// folder and takes a new file, and `path` is not itself a folder. A run that would
/// fail only at its first write fails here instead, with the fix.
pub fn check_writable(path: &Path) -> Result<()> {
    let refuse = |problem: String| Err(Error::output(path, std::io::Error::other(problem)));
    if path.is_dir() {
        return refuse("it is a folder; give the path of a file in it instead".into());
    }
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !folder.is_dir() {
        return refuse(format!(
            "its folder {} does not exist; create it (mkdir -p) or write into an existing folder",
            folder.display()
        ));
    }
    // Writable is known only by trying: permissions, read-only mounts, quotas.
    let probe = temporary_path(&folder.join(".tomomesh-write-check"));
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => refuse(format!(
            "its folder {} does not take new files ({e}); write into a folder you can write to",
            folder.display()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_in_a_missing_folder_or_on_a_folder_is_refused() {
        let dir = std::env::temp_dir().join(format!("tomomesh-check-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert!(check_writable(&dir.join("mesh.msh")).is_ok());
        let missing = check_writable(&dir.join("no-such-folder").join("mesh.msh"))
            .expect_err("a missing folder")
            .to_string();
        assert!(missing.contains("does not exist"), "{missing}");
        let folder = check_writable(&dir).expect_err("a folder").to_string();
        assert!(folder.contains("is a folder"), "{folder}");
        // The check leaves nothing behind.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
