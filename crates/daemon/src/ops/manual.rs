//! Man pages from a binary's clap definitions (`tricald generate man`, `trical generate man`):
//! one page for the command and one for each subcommand, `trical-run-start.1` and so on, as a
//! Debian package installs them under `/usr/share/man/man1`.

use std::path::{Path, PathBuf};

/// Writes `<name>.1` for `command` and `<name>-<sub>.1` for each of its subcommands, at every
/// depth, into `dir`; returns the files written.
pub fn write_man_pages(command: clap::Command, dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut command = command;
    command.build();
    let mut written = Vec::new();
    write_page(&command, command.get_name().to_string(), dir, &mut written)?;
    Ok(written)
}

fn write_page(
    command: &clap::Command,
    name: String,
    dir: &Path,
    written: &mut Vec<PathBuf>,
) -> std::io::Result<()> {
    let page = command.clone().name(name.clone());
    let mut bytes = Vec::new();
    clap_mangen::Man::new(page).render(&mut bytes)?;
    let path = dir.join(format!("{name}.1"));
    std::fs::write(&path, bytes)?;
    written.push(path);
    // `help` gets its page (the list names it) but not one per command it can explain.
    if command.get_name() != "help" {
        for sub in command.get_subcommands() {
            write_page(sub, format!("{name}-{}", sub.get_name()), dir, written)?;
        }
    }
    Ok(())
}
