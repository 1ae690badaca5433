//! How the iceoryx2 transport sets up its logger and its files and explains a failed start
//! (`docs/DEPLOYMENT.md`): the root path and file prefix from [`IceoryxOptions`] applied to the
//! iceoryx2 config, its logger's level ([`default_log_level`]), a private root path checked (owner, mode 0700) before iceoryx2 writes into
//! it and the group/other access iceoryx2 grants inside it removed afterwards, and the start-up
//! error for a service that exists with settings gridsentry cannot use, naming the service, the
//! setting (its value and the one needed) and the fix.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path as StdPath, PathBuf};

use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::static_config::publish_subscribe::StaticConfig;

use super::TransportError;
use super::iceoryx::{FrameHeader, IceoryxOptions, TopicQos};

/// iceoryx2's own logger level unless `IOX2_LOG_LEVEL` says otherwise: the most verbose level
/// `RUST_LOG` asks for, else `Error` (`crate::logging`). iceoryx2 logs to stderr at `Info` by
/// default, and a warning such as "Lost chunk" comes with the whole port state (kilobytes).
pub fn default_log_level() -> LogLevel {
    use tracing_subscriber::filter::LevelFilter;
    match crate::logging::requested_max_level() {
        Some(LevelFilter::TRACE) => LogLevel::Trace,
        Some(LevelFilter::DEBUG) => LogLevel::Debug,
        Some(LevelFilter::INFO) => LogLevel::Info,
        Some(LevelFilter::WARN) => LogLevel::Warn,
        _ => LogLevel::Error,
    }
}

/// iceoryx2's built-in root path (Linux), shared by every user of the host.
pub const SHARED_ROOT_PATH: &str = "/tmp/iceoryx2/";

fn failed(message: String) -> TransportError {
    TransportError::Failed {
        transport: super::iceoryx::TRANSPORT_NAME,
        message,
    }
}

/// Apply [`IceoryxOptions::root_path`] / [`IceoryxOptions::file_prefix`] to `config`. Returns
/// the root path when it is private (anything but [`SHARED_ROOT_PATH`], whether it came from
/// the options or from an iceoryx2 config file), after [`prepare_private_root`].
pub(crate) fn apply_paths(
    config: &mut Config,
    opts: &IceoryxOptions,
) -> Result<Option<PathBuf>, TransportError> {
    if let Some(root) = &opts.root_path {
        if !root.is_absolute() {
            return Err(failed(format!(
                "iceoryx2 root path {} is not absolute: give an absolute directory (e.g. \
                 /run/gridsentry/iceoryx2)",
                root.display()
            )));
        }
        let mut text = root.to_string_lossy().into_owned();
        if !text.ends_with('/') {
            text.push('/');
        }
        let path = Path::new(text.as_bytes())
            .map_err(|e| failed(format!("iceoryx2 root path {text}: {e:?}")))?;
        config.global.set_root_path(&path);
    }
    if let Some(prefix) = &opts.file_prefix {
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| {
            failed(format!(
                "iceoryx2 file prefix {prefix:?}: {e:?} (use letters, digits, '_' or '-')"
            ))
        })?;
    }
    let root = String::from_utf8_lossy(config.global.root_path().as_bytes()).into_owned();
    if root == SHARED_ROOT_PATH {
        return Ok(None);
    }
    let root = PathBuf::from(root);
    prepare_private_root(&root)?;
    Ok(Some(root))
}

/// The effective user id of this process (`/proc/self` belongs to it).
fn own_uid() -> Result<u32, TransportError> {
    std::fs::metadata("/proc/self")
        .map(|m| m.uid())
        .map_err(|e| {
            failed(format!(
                "cannot read /proc/self to learn this user's id: {e}"
            ))
        })
}

/// Create `root` with mode 0700 when it is missing (parents too, 0700), then check that it is a
/// directory (not a symbolic link) owned by this user with no group or other access.
pub fn prepare_private_root(root: &StdPath) -> Result<(), TransportError> {
    let shown = root.display();
    if std::fs::symlink_metadata(root).is_err() {
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(root)
            .map_err(|e| {
                failed(format!(
                    "cannot create the iceoryx2 root path {shown}: {e} (create it for the \
                     gridsentry user with mode 0700, or choose another \
                     transport.iceoryx2_options.root_path)"
                ))
            })?;
        // The umask may have taken bits away; 0700 it is.
        std::fs::set_permissions(root, std::fs::Permissions::from_mode(0o700))
            .map_err(|e| failed(format!("chmod 700 {shown}: {e}")))?;
    }
    let meta = std::fs::symlink_metadata(root)
        .map_err(|e| failed(format!("iceoryx2 root path {shown}: {e}")))?;
    if !meta.is_dir() {
        return Err(failed(format!(
            "iceoryx2 root path {shown} is not a directory (a symbolic link or a file): give a \
             directory owned by the gridsentry user with mode 0700"
        )));
    }
    let uid = own_uid()?;
    if meta.uid() != uid {
        return Err(failed(format!(
            "iceoryx2 root path {shown} belongs to user id {}, not to this user ({uid}): another \
             user could change the services in it; remove it or choose a directory of the \
             gridsentry user (mode 0700)",
            meta.uid()
        )));
    }
    let mode = meta.mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(failed(format!(
            "iceoryx2 root path {shown} has mode {mode:04o}: other users can reach the iceoryx2 \
             services in it; run `chmod 700 {shown}`"
        )));
    }
    Ok(())
}

/// After the node and the ports exist: take away the group/other access iceoryx2 gives what it
/// creates under a private root (its directories are 0750), and make the global management
/// segment of this prefix in `/dev/shm` (0666 by design, for multi-user setups) owner-only. Best
/// effort: a failure is logged.
pub(crate) fn restrict_private_files(root: &StdPath, config: &Config) {
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let Ok(meta) = std::fs::symlink_metadata(&path) else {
                continue;
            };
            if meta.is_dir() {
                stack.push(path.clone());
            }
            restrict(&path, &meta);
        }
    }
    let prefix = String::from_utf8_lossy(config.global.prefix.as_bytes()).into_owned();
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.starts_with(&prefix)
                && name.ends_with(".global_mgmt")
                && let Ok(meta) = std::fs::symlink_metadata(entry.path())
            {
                restrict(&entry.path(), &meta);
            }
        }
    }
}

fn restrict(path: &StdPath, meta: &std::fs::Metadata) {
    let mode = meta.mode() & 0o777;
    if mode & 0o077 == 0 || meta.file_type().is_symlink() {
        return;
    }
    let private = mode & 0o700;
    if let Err(e) = std::fs::set_permissions(path, std::fs::Permissions::from_mode(private)) {
        tracing::warn!(
            "iceoryx2: cannot restrict {} to mode {private:04o}: {e}",
            path.display()
        );
    }
}

/// The start-up error for a pub/sub service that could not be opened or created. When it exists
/// with settings gridsentry cannot use, the message names the service, the setting with the
/// existing value and the needed one, and the fix.
pub(crate) fn open_error(
    node: &Node<ipc_threadsafe::Service>,
    service: &str,
    qos: &TopicQos,
    error: PublishSubscribeOpenOrCreateError,
) -> TransportError {
    use PublishSubscribeOpenError as E;
    let PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(open) = error else {
        return failed(format!("pub/sub service {service}: {error:?}"));
    };
    let existing = existing_config(node, service);
    let setting = |key: &str, needed: String, has: Option<String>| {
        let has = has.map_or_else(String::new, |v| format!(" (it has {v})"));
        format!("{key} {needed}{has}")
    };
    let what = match open {
        E::DoesNotSupportRequestedAmountOfPublishers => setting(
            "max_publishers",
            format!(">= {}", qos.max_publishers),
            existing.as_ref().map(|c| c.max_publishers().to_string()),
        ),
        E::DoesNotSupportRequestedAmountOfSubscribers => setting(
            "max_subscribers",
            format!(">= {}", qos.max_subscribers),
            existing.as_ref().map(|c| c.max_subscribers().to_string()),
        ),
        E::DoesNotSupportRequestedAmountOfNodes => setting(
            "max_nodes",
            format!(">= {}", qos.max_nodes),
            existing.as_ref().map(|c| c.max_nodes().to_string()),
        ),
        E::DoesNotSupportRequestedMinBufferSize => setting(
            "subscriber_max_buffer_size",
            format!(">= {}", qos.subscriber_max_buffer_size),
            existing
                .as_ref()
                .map(|c| c.subscriber_max_buffer_size().to_string()),
        ),
        E::DoesNotSupportRequestedMinHistorySize => setting(
            "history_size",
            format!(">= {}", qos.history_size),
            existing.as_ref().map(|c| c.history_size().to_string()),
        ),
        E::DoesNotSupportRequestedMinSubscriberBorrowedSamples => setting(
            "subscriber_max_borrowed_samples",
            format!(">= {}", qos.subscriber_max_borrowed_samples),
            existing
                .as_ref()
                .map(|c| c.subscriber_max_borrowed_samples().to_string()),
        ),
        E::IncompatibleOverflowBehavior => setting(
            "enable_safe_overflow",
            format!("= {}", qos.enable_safe_overflow),
            existing.as_ref().map(|c| c.has_safe_overflow().to_string()),
        ),
        E::IncompatibleTypes => {
            "payload type [u8] with user header FrameHeader (it carries another type)".to_string()
        }
        E::IncompatibleMessagingPattern => {
            "messaging pattern publish-subscribe (it is another pattern)".to_string()
        }
        E::InsufficientPermissions => {
            return failed(format!(
                "pub/sub service {service} exists but this user may not open it (created by \
                 another user): run every gridsentry process as the same dedicated user with a \
                 private iceoryx2 root path and prefix (transport.iceoryx2_options.root_path, \
                 file_prefix; docs/DEPLOYMENT.md)"
            ));
        }
        other => return failed(format!("pub/sub service {service}: {other:?}")),
    };
    failed(format!(
        "iceoryx2 service {service} already exists with settings gridsentry cannot use: it needs \
         {what}. Another process created it first. Fix: stop the processes using {service} so \
         that iceoryx2 removes it, or start gridsentry with its own service prefix \
         (--service-prefix) or a private iceoryx2 root path and file prefix \
         (transport.iceoryx2_options.root_path, file_prefix; docs/DEPLOYMENT.md). The settings \
         of every topic are in `topic_qos` (src/transport/iceoryx.rs)"
    ))
}

/// The static config of an existing service, opened without requirements (None when even that
/// fails, e.g. another payload type).
fn existing_config(node: &Node<ipc_threadsafe::Service>, service: &str) -> Option<StaticConfig> {
    let name = ServiceName::new(service).ok()?;
    let factory = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .open()
        .ok()?;
    Some(*factory.static_config())
}
