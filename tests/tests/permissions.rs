//! Issue 8, permissions: the shared-memory and iceoryx2 files the project creates are
//! owner-only, and a client in another process of the same user still works with them.

use anyhow::{Result, ensure};
use mti_tests::Instance;
use mti_transport::owner_only;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Every file of the instance: in `/dev/shm` (its prefix, management segment included) and
/// under the root path (files, sockets and folders), with its mode.
fn instance_files(inst: &Instance) -> Result<Vec<(PathBuf, u32, bool)>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/dev/shm")? {
        let e = e?;
        if e.file_name()
            .to_string_lossy()
            .starts_with(&inst.transport.prefix)
        {
            let m = std::fs::symlink_metadata(e.path())?;
            out.push((e.path(), m.mode(), m.is_dir()));
        }
    }
    fn walk(dir: &Path, out: &mut Vec<(PathBuf, u32, bool)>) -> Result<()> {
        for e in std::fs::read_dir(dir)? {
            let p = e?.path();
            let m = std::fs::symlink_metadata(&p)?;
            out.push((p.clone(), m.mode(), m.is_dir()));
            if m.is_dir() {
                walk(&p, out)?;
            }
        }
        Ok(())
    }
    walk(Path::new(&inst.transport.root_path), &mut out)?;
    Ok(out)
}

#[test]
fn the_instance_files_of_driver_filter_and_client_are_owner_only() -> Result<()> {
    let inst = Instance::new("[driver]\nrate = 200.0\n")?;
    let root = PathBuf::from(&inst.transport.root_path);
    ensure!(!root.exists(), "the root path exists before the start");
    let mut driver = inst.spawn("mti-driver", &[])?;
    let mut filter = inst.spawn("mti-filter", &[])?;

    // a client of the same user in this (another) process receives filtered samples
    let client = inst.client()?;
    let mut sub = client.subscribe_filtered()?;
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut received = 0u64;
    while received < 50 && Instant::now() < deadline {
        if sub.recv_timeout(Duration::from_millis(100))?.is_some() {
            received += 1;
        }
    }
    ensure!(
        received >= 50,
        "the client got {received} filtered samples\ndriver: {}\nfilter: {}",
        driver.log_text(),
        filter.log_text()
    );

    let files = instance_files(&inst)?;
    let shm: Vec<_> = files
        .iter()
        .filter(|(p, _, _)| p.starts_with("/dev/shm"))
        .collect();
    // data segments, their management, connections, and iceoryx2's per-prefix management
    ensure!(
        shm.len() >= 5,
        "only {} files in /dev/shm: {shm:?}",
        shm.len()
    );
    ensure!(
        shm.iter()
            .any(|(p, _, _)| p.to_string_lossy().ends_with(".global_mgmt")),
        "no management segment among {shm:?}"
    );
    let under_root = files.len() - shm.len();
    ensure!(
        under_root >= 10,
        "only {under_root} entries under the root path"
    );

    let mut open = Vec::new();
    for (path, mode, is_dir) in &files {
        // iceoryx2 makes its folders 0750 inside the root; the root itself is 0700, so nobody
        // else may enter them: folders below the root only need no bits for others
        let ok = if *is_dir {
            mode & 0o007 == 0
        } else {
            owner_only(*mode)
        };
        if !ok {
            open.push(format!("{:o} {}", mode & 0o7777, path.display()));
        }
    }
    let root_mode = std::fs::metadata(&root)?.permissions().mode() & 0o7777;
    ensure!(
        root_mode == 0o700,
        "the root path {} has mode {root_mode:o}",
        root.display()
    );
    ensure!(open.is_empty(), "not owner-only:\n{}", open.join("\n"));

    drop(sub);
    drop(client);
    driver.signal(libc::SIGTERM);
    filter.signal(libc::SIGTERM);
    ensure!(
        driver.wait_exit(Duration::from_secs(5))? == Some(0),
        "{}",
        driver.log_text()
    );
    ensure!(
        filter.wait_exit(Duration::from_secs(5))? == Some(0),
        "{}",
        filter.log_text()
    );
    ensure!(
        inst.shm_files().is_empty(),
        "left in /dev/shm: {:?}",
        inst.shm_files()
    );
    Ok(())
}

/// A root path that exists with group and other bits (as `/tmp/iceoryx2/` may) is narrowed to
/// 0700 by the first process that uses it.
#[test]
fn an_existing_open_root_path_is_narrowed() -> Result<()> {
    let inst = Instance::new("")?;
    let root = PathBuf::from(&inst.transport.root_path);
    std::fs::create_dir_all(&root)?;
    std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o777))?;
    let client = inst.client()?;
    let sub = client.subscribe_raw()?;
    let mode = std::fs::metadata(&root)?.permissions().mode() & 0o7777;
    ensure!(mode == 0o700, "the root path has mode {mode:o}");
    let open: Vec<_> = instance_files(&inst)?
        .into_iter()
        .filter(|(_, m, d)| if *d { m & 0o007 != 0 } else { !owner_only(*m) })
        .collect();
    ensure!(open.is_empty(), "not owner-only: {open:?}");
    drop(sub);
    drop(client);
    Ok(())
}
