//! Writing the three documents of a run atomically into a directory.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::certificate::Certificate;
use crate::dcc::{dcc_xml, DCC_FILE};
use crate::error::ReportError;
use crate::html::certificate_html;
use crate::passport::passport_text;

/// File name of the certificate written by [`write_certificate`].
pub const CERTIFICATE_FILE: &str = "report.html";
/// File name of the passport written by [`write_certificate`].
pub const PASSPORT_FILE: &str = "passport.txt";

/// Writes the certificate (`report.html`), the passport (`passport.txt`) and the DCC
/// (`dcc.xml`, see [`dcc_xml`]) into `dir`, creating it. Each file is replaced atomically (a temporary file in `dir`, fsynced, renamed
/// over the target, then the directory fsynced), so a reader sees the old file or the new one,
/// never a part. Returns the paths of the certificate and the passport (the DCC is
/// `dir/`[`DCC_FILE`]).
pub fn write_certificate(
    dir: &Path,
    cert: &Certificate,
) -> Result<(PathBuf, PathBuf), ReportError> {
    let html = certificate_html(cert)?;
    let text = passport_text(cert);
    let dcc = dcc_xml(cert)?;
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let html_path = dir.join(CERTIFICATE_FILE);
    let text_path = dir.join(PASSPORT_FILE);
    atomic_write(&html_path, html.as_bytes())?;
    atomic_write(&text_path, text.as_bytes())?;
    atomic_write(&dir.join(DCC_FILE), dcc.as_bytes())?;
    sync_dir(dir)?;
    Ok((html_path, text_path))
}

fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ReportError::Io { path, source }
    };
    let mut tmp_name = path.as_os_str().to_owned();
    tmp_name.push(format!(".tmp{}", std::process::id()));
    let tmp = PathBuf::from(tmp_name);
    let result = (|| {
        let mut file = File::create(&tmp).map_err(io(&tmp))?;
        file.write_all(bytes).map_err(io(&tmp))?;
        file.sync_all().map_err(io(&tmp))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(io(path))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn sync_dir(dir: &Path) -> Result<(), ReportError> {
    #[cfg(unix)]
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|source| ReportError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}
