//! The iceoryx2 link between the daemons: service names, their quality of service, and the
//! iceoryx2 configuration. Both daemons open services only through here, so the two sides
//! always agree.
//!
//! # Services
//! Names are namespaced by the cell (`cell/<name>/...`), so two cells on one host never
//! meet. Message types carry versioned type names with a fingerprint of their layout
//! (`finishing_cell::Trajectory/v3#<16 hex>`, see [`crate::msg::layout`]), which iceoryx2
//! compares with the service's along with size and alignment: a daemon built with another
//! layout, even of the same size, gets [`IpcError::Incompatible`] naming the service instead
//! of misreading memory.
//!
//! | service | type | direction | history | buffer | when full |
//! |---|---|---|---|---|---|
//! | `trajectory` | `Trajectory` | planner → executor | 0: a late executor must not run old plans | 8 | kept (planner sees the count) |
//! | `params` | `ProcessParams` | planner → executor | 0: old contact parameters must not reach a restarted executor | 1 | latest wins |
//! | `heartbeat` | `Heartbeat` | planner → executor | 0 | 1 | latest wins |
//! | `state` | `RobotState` | executor → planner | 1 | 1 | latest wins |
//! | `events` | `ExecutorEvent` | executor → planner | 0 | 64 | oldest dropped |
//! | `feedback` | `Feedback` | executor → planner | 4 | 16 | oldest dropped |
//!
//! Two event services (no payload) go with them:
//!
//! | service | direction | notifiers / listeners | what |
//! |---|---|---|---|
//! | `ingest-wake` | planner → executor | 8 / 4 | notified after each trajectory or parameters sent: the executor's ingest thread, which waits on it, wakes at once instead of at its next poll (`--ingest-poll-us`, still the longest wait, so a sender that does not notify is served as before) |
//! | `notify` | executor → planner | 2 / 8 | notified by the executor's telemetry thread whenever it has published state, events or feedback, so that a planner sleeps on a listener until something arrives instead of polling ([`event::NOTIFY`]) |
//!
//! A notification costs the sender one `sendto` (13–15 µs measured here) only when the
//! listener has consumed the previous one; until then it only sets a bit in shared memory.
//! Heartbeats do not notify: the executor's watchdog works in hundreds of milliseconds.
//!
//! History only reaches a late subscriber when the publisher sends or calls
//! `update_connections()` after it joined: publishers with history call it periodically.
//!
//! # Configuration
//! `configs/iceoryx2.toml` (embedded) or a file given on the command line, parsed strictly:
//! a key iceoryx2 would silently ignore is an error naming the key.

use core::fmt::Debug;

use iceoryx2::config::Config;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use crate::embedded::FileRef;
use crate::msg::layout::WireType;

/// The iceoryx2 service flavour the daemons use (inter-process; ports stay on their thread).
pub type Svc = iceoryx2::service::ipc::Service;
/// A publisher of `T` on one of the cell's services.
pub type Pub<T> = iceoryx2::port::publisher::Publisher<Svc, T, ()>;
/// A subscriber of `T` on one of the cell's services.
pub type Sub<T> = iceoryx2::port::subscriber::Subscriber<Svc, T, ()>;
/// A notifier on one of the cell's event services.
pub type Notifier = iceoryx2::port::notifier::Notifier<Svc>;
/// A listener on one of the cell's event services.
pub type Listener = iceoryx2::port::listener::Listener<Svc>;

/// One event service's capacities. See the module table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventQos {
    /// Notifiers allowed.
    pub notifiers: usize,
    /// Listeners allowed.
    pub listeners: usize,
}

/// The cell's event services.
pub mod event {
    use super::EventQos;

    /// Wakes the executor's ingest thread after a trajectory or parameters were sent.
    pub const INGEST_WAKE: (&str, EventQos) = ("ingest-wake", EventQos { notifiers: 8, listeners: 4 });
    /// "The executor published something": wakes a planner waiting for state, events or
    /// feedback.
    pub const NOTIFY: (&str, EventQos) = ("notify", EventQos { notifiers: 2, listeners: 8 });
}

/// One service's quality of service. See the module table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Samples kept for late subscribers.
    pub history: usize,
    /// Subscriber buffer.
    pub buffer: usize,
    /// Overwrite the oldest sample when the buffer is full.
    pub safe_overflow: bool,
    /// Publishers allowed.
    pub publishers: usize,
    /// Subscribers allowed.
    pub subscribers: usize,
}

/// The cell's services and their settings.
pub mod service {
    use super::Qos;

    /// Trajectories.
    pub const TRAJECTORY: (&str, Qos) =
        ("trajectory", Qos { history: 0, buffer: 8, safe_overflow: false, publishers: 4, subscribers: 4 });
    /// Process parameters.
    pub const PARAMS: (&str, Qos) = ("params", Qos { history: 0, buffer: 1, safe_overflow: true, publishers: 4, subscribers: 4 });
    /// Planner heartbeats.
    pub const HEARTBEAT: (&str, Qos) =
        ("heartbeat", Qos { history: 0, buffer: 1, safe_overflow: true, publishers: 4, subscribers: 4 });
    /// Robot state.
    pub const STATE: (&str, Qos) = ("state", Qos { history: 1, buffer: 1, safe_overflow: true, publishers: 2, subscribers: 8 });
    /// Executor events.
    pub const EVENTS: (&str, Qos) =
        ("events", Qos { history: 0, buffer: 64, safe_overflow: true, publishers: 2, subscribers: 8 });
    /// Trial feedback.
    pub const FEEDBACK: (&str, Qos) =
        ("feedback", Qos { history: 4, buffer: 16, safe_overflow: true, publishers: 2, subscribers: 8 });
}

/// A failure of the link, with what to do about it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum IpcError {
    /// The iceoryx2 settings file is unusable.
    Config(String),
    /// A name is not a valid iceoryx2 name.
    Name(String),
    /// The service exists with another message layout or settings.
    Incompatible {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// iceoryx2 failed (it says `InternalError` or `InsufficientPermissions`) and one of its
    /// files or folders is not ours to use: another user's daemons made them.
    Permission {
        /// What was being done.
        what: String,
        /// The folder or file we may not write.
        path: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// Another iceoryx2 failure.
    Other {
        /// What was being done.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
}

impl core::fmt::Display for IpcError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "iceoryx2 settings: {e}"),
            Self::Name(e) => write!(f, "invalid iceoryx2 name: {e}"),
            Self::Incompatible { service, detail } => write!(
                f,
                "service '{service}' exists with a different message layout or settings ({detail}): a planner or executor of another version is running on this cell, or left files behind — stop it, or run `executor clean`"
            ),
            Self::Permission { what, path, detail } => write!(
                f,
                "{what}: permission denied on {path} (iceoryx2: {detail}): the cell's iceoryx2 files belong to another user — run the planner and the executor as the same user, remove the files as their owner (`executor clean`), or give this user its own `root-path` and `prefix` in an --ipc-config file"
            ),
            Self::Other { what, detail } => write!(f, "{what}: {detail}"),
        }
    }
}

impl core::error::Error for IpcError {}

fn collect_keys(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
    if let toml::Value::Table(t) = v {
        for (k, v) in t {
            let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            out.push(path.clone());
            collect_keys(v, &path, out);
        }
    }
}

/// Parses iceoryx2 settings strictly: every key must be one iceoryx2 knows.
pub fn parse_config(text: &str, source: &str) -> Result<Config, IpcError> {
    let cfg: Config = toml::from_str(text).map_err(|e| IpcError::Config(format!("{source}: {}", e.to_string().trim_end())))?;
    let given: toml::Value = toml::from_str(text).map_err(|e| IpcError::Config(format!("{source}: {e}")))?;
    let known: toml::Value = toml::Value::try_from(&cfg).map_err(|e| IpcError::Config(format!("{source}: {e}")))?;
    let (mut g, mut k) = (Vec::new(), Vec::new());
    collect_keys(&given, "", &mut g);
    collect_keys(&known, "", &mut k);
    if let Some(bad) = g.iter().find(|p| !k.contains(p)) {
        return Err(IpcError::Config(format!("{source}: unknown key '{bad}' (iceoryx2 keys are kebab-case, e.g. 'root-path')")));
    }
    Ok(cfg)
}

/// Loads iceoryx2 settings from a file (or the embedded default).
pub fn load_config(file: &FileRef) -> Result<Config, IpcError> {
    let text = file.read().map_err(IpcError::Config)?;
    parse_config(&text, &file.display())
}

/// A service name of the cell: `cell/<namespace>/<what>`.
pub fn service_name(namespace: &str, what: &str) -> Result<ServiceName, IpcError> {
    let s = format!("cell/{namespace}/{what}");
    ServiceName::new(&s).map_err(|e| IpcError::Name(format!("'{s}': {e:?}")))
}

/// A node with signal handling left to the daemon (iceoryx2 would otherwise install its own
/// handler lazily and swallow SIGINT/SIGTERM inside waits).
pub fn node(config: &Config, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let n = NodeName::new(name).map_err(|e| IpcError::Name(format!("node '{name}': {e:?}")))?;
    NodeBuilder::new()
        .config(config)
        .name(&n)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| failure(config, format!("create node '{name}'"), format!("{e:?}")))
}

/// iceoryx2 reports a file it may not open as `InternalError` (or `InsufficientPermissions`)
/// without naming it. This looks for the reason: a folder under `root-path` (or the nearest
/// existing one above it) where this user cannot create a file, or a shared-memory file of the
/// cell's prefix it cannot open for reading and writing.
pub fn permission_problem(config: &Config) -> Option<String> {
    use std::path::{Path, PathBuf};
    let g = &config.global;
    let dirs = [g.root_path().to_string(), g.service_dir().to_string(), g.node_dir().to_string()];
    for d in dirs {
        // The folder, or the nearest existing one above it (where iceoryx2 would create it).
        let mut p = PathBuf::from(d);
        while !p.exists() {
            match p.parent() {
                Some(q) => p = q.to_path_buf(),
                None => break,
            }
        }
        if !p.is_dir() {
            continue;
        }
        let probe = p.join(format!(".fcell-permission-probe-{}", std::process::id()));
        match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
            Ok(_) => {
                let _ = std::fs::remove_file(&probe);
            }
            Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => return Some(p.display().to_string()),
            Err(_) => {}
        }
    }
    let prefix = g.prefix.to_string();
    let shm = Path::new("/dev/shm");
    for entry in std::fs::read_dir(shm).ok()?.flatten() {
        if entry.file_name().to_string_lossy().starts_with(&prefix)
            && let Err(e) = std::fs::OpenOptions::new().read(true).write(true).open(entry.path())
            && e.kind() == std::io::ErrorKind::PermissionDenied
        {
            return Some(entry.path().display().to_string());
        }
    }
    None
}

/// An iceoryx2 failure while doing `what`: [`IpcError::Permission`] when iceoryx2 gives no
/// reason and [`permission_problem`] finds one, else [`IpcError::Other`].
fn failure(config: &Config, what: String, detail: String) -> IpcError {
    if (detail.contains("InternalError") || detail.contains("InsufficientPermissions"))
        && let Some(path) = permission_problem(config)
    {
        return IpcError::Permission { what, path, detail };
    }
    IpcError::Other { what, detail }
}

/// Opens (or creates) one of the cell's services with its fixed settings. `T` is a
/// [`wire_struct!`](crate::wire_struct) type, so its name carries its layout's fingerprint.
pub fn open<T: Debug + WireType + 'static>(
    node: &Node<ipc::Service>,
    namespace: &str,
    svc: (&str, Qos),
) -> Result<PortFactory<ipc::Service, T, ()>, IpcError> {
    let (what, q) = svc;
    let name = service_name(namespace, what)?;
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .history_size(q.history)
        .subscriber_max_buffer_size(q.buffer)
        .enable_safe_overflow(q.safe_overflow)
        .max_publishers(q.publishers)
        .max_subscribers(q.subscribers)
        .open_or_create()
        .map_err(|e| {
            let detail = format!("{e:?}; this side's payload type is '{}'", T::WIRE_NAME);
            if detail.contains("Incompatible") || detail.contains("DoesNotSupport") {
                IpcError::Incompatible { service: name.to_string(), detail }
            } else {
                failure(node.config(), format!("open service '{name}'"), detail)
            }
        })
}

/// A publisher on one of the cell's services ([`open`], then the port).
pub fn publisher<T: Debug + WireType + 'static>(
    node: &Node<ipc::Service>,
    namespace: &str,
    svc: (&str, Qos),
) -> Result<Pub<T>, IpcError> {
    open::<T>(node, namespace, svc)?
        .publisher_builder()
        .create()
        .map_err(|e| failure(node.config(), format!("{} publisher", svc.0), format!("{e:?}")))
}

/// A subscriber on one of the cell's services ([`open`], then the port).
pub fn subscriber<T: Debug + WireType + 'static>(
    node: &Node<ipc::Service>,
    namespace: &str,
    svc: (&str, Qos),
) -> Result<Sub<T>, IpcError> {
    open::<T>(node, namespace, svc)?
        .subscriber_builder()
        .create()
        .map_err(|e| failure(node.config(), format!("{} subscriber", svc.0), format!("{e:?}")))
}

/// Opens (or creates) one of the cell's event services with its fixed capacities.
pub fn open_event(
    node: &Node<ipc::Service>,
    namespace: &str,
    svc: (&str, EventQos),
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
    let (what, q) = svc;
    let name = service_name(namespace, what)?;
    node.service_builder(&name).event().max_notifiers(q.notifiers).max_listeners(q.listeners).open_or_create().map_err(|e| {
        let detail = format!("{e:?}");
        if detail.contains("Incompatible") || detail.contains("DoesNotSupport") {
            IpcError::Incompatible { service: name.to_string(), detail }
        } else {
            failure(node.config(), format!("open event service '{name}'"), detail)
        }
    })
}

/// A notifier on the executor's ingest wake-up ([`event::INGEST_WAKE`]), for a sender of
/// trajectories and parameters: call `notify()` after each send (errors can be ignored — the
/// executor then finds the message at its next poll).
pub fn ingest_notifier(node: &Node<ipc::Service>, namespace: &str) -> Result<Notifier, IpcError> {
    open_event(node, namespace, event::INGEST_WAKE)?
        .notifier_builder()
        .create()
        .map_err(|e| IpcError::Other { what: "ingest wake-up notifier".into(), detail: format!("{e:?}") })
}

/// Names and process ids of the live nodes whose name starts with `prefix`; dead ones are
/// cleaned up on the way (their files removed). Returns (alive, dead cleaned).
pub fn scan_nodes(config: &Config, prefix: &str) -> (Vec<(String, u32)>, usize) {
    let mut alive = Vec::new();
    let mut dead = 0;
    let _ = Node::<ipc::Service>::list(config, |state| {
        match state {
            NodeState::Alive(v) => {
                if let Some(d) = v.details() {
                    let name = d.name().to_string();
                    if name.starts_with(prefix) {
                        alive.push((name, d.process_id().value() as u32));
                    }
                }
            }
            NodeState::Dead(v) => dead += usize::from(v.try_remove_stale_resources().is_ok()),
            _ => {}
        }
        CallbackProgression::Continue
    });
    (alive, dead)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_settings_parse_and_typos_are_named() {
        let cfg = load_config(&FileRef::default_ipc()).unwrap();
        assert_eq!(cfg.global.prefix.to_string(), "fcell_");
        let e = parse_config("[global]\nprefixx = \"a_\"\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("unknown key 'global.prefixx'"), "{e}");
        let e = parse_config("[defaults.publish_subscribe]\nmax-publishers = 2\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("defaults.publish_subscribe"), "{e}");
        let e = parse_config("[global]\nprefix = 3\n", "t.toml").unwrap_err();
        assert!(e.to_string().starts_with("iceoryx2 settings: t.toml"), "{e}");
    }

    /// Settings private to one test: own prefix and root directory, so nothing meets the
    /// daemons or other tests.
    fn private_config(tag: &str) -> Config {
        let root = format!("/tmp/fcell-test-{}-{tag}/", std::process::id());
        let text = format!("[global]\nprefix = \"fct{}{tag}_\"\nroot-path = \"{root}\"\n", std::process::id());
        parse_config(&text, "test").unwrap()
    }

    crate::wire_struct! {
    #[wire_name = "test::Probe/v1"]
    #[derive(Debug, Clone, Copy, Default)]
    #[repr(C)]
    struct Probe {
        a: u32,
        b: u32,
        c: u64,
    }
    }

    mod other_build {
        use iceoryx2::prelude::ZeroCopySend;

        // The same struct "in another build": same wire name, same size and alignment, two
        // fields swapped.
        crate::wire_struct! {
        #[wire_name = "test::Probe/v1"]
        #[derive(Debug, Clone, Copy, Default)]
        #[repr(C)]
        pub struct Probe {
            pub b: u32,
            pub a: u32,
            pub c: u64,
        }
        }
        /// What today's plain derive gives for the same pair: name and size only.
        #[derive(Debug, Clone, Copy, Default, iceoryx2::prelude::ZeroCopySend)]
        #[type_name("test::PlainProbe/v1")]
        #[repr(C)]
        pub struct PlainA {
            pub a: u32,
            pub b: u32,
            pub c: u64,
        }
        /// See [`PlainA`].
        #[derive(Debug, Clone, Copy, Default, iceoryx2::prelude::ZeroCopySend)]
        #[type_name("test::PlainProbe/v1")]
        #[repr(C)]
        pub struct PlainB {
            pub b: u32,
            pub a: u32,
            pub c: u64,
        }
    }

    #[test]
    fn a_layout_change_at_the_same_name_and_size_is_refused_naming_the_service() {
        let cfg = private_config("fp");
        let planner = node(&cfg, "test-planner").unwrap();
        let executor = node(&cfg, "test-executor").unwrap();
        assert_eq!(size_of::<Probe>(), size_of::<other_build::Probe>());

        // The premise: iceoryx2 alone compares name, size and alignment, so a plain derive
        // lets the swapped layout in.
        let plain = service_name("t", "plain").unwrap();
        let _a = planner.service_builder(&plain).publish_subscribe::<other_build::PlainA>().open_or_create().unwrap();
        assert!(executor.service_builder(&plain).publish_subscribe::<other_build::PlainB>().open().is_ok());

        let _created = open::<Probe>(&planner, "t", service::FEEDBACK).unwrap();
        // The same layout opens from another node.
        let same = open::<Probe>(&executor, "t", service::FEEDBACK).unwrap();
        drop(same);
        // The swapped layout is refused, naming the service and this side's type.
        let e = open::<other_build::Probe>(&executor, "t", service::FEEDBACK).unwrap_err();
        let IpcError::Incompatible { service, detail } = &e else { panic!("{e:?}") };
        assert_eq!(service, "cell/t/feedback");
        assert!(detail.contains("IncompatibleTypes"), "{detail}");
        assert!(detail.contains("test::Probe/v1#"), "{detail}");
        assert!(e.to_string().contains("service 'cell/t/feedback' exists with a different message layout"), "{e}");
        drop((_a, _created, planner, executor));
        remove_private_files(&format!("fct{}fp_", std::process::id()), &format!("/tmp/fcell-test-{}-fp", std::process::id()));
    }

    /// The part of the permission test that runs as the other user: a node under a folder of
    /// root's (mode 0700) must fail with `Permission` naming that folder.
    fn node_under_a_foreign_folder(root: &str, prefix: &str) {
        let cfg = parse_config(&format!("[global]\nprefix = \"{prefix}\"\nroot-path = \"{root}\"\n"), "test").unwrap();
        let e = node(&cfg, "perm-test").expect_err("a node was created under a folder we may not write");
        let IpcError::Permission { what, path, detail } = &e else { panic!("not a permission error: {e:?}") };
        assert_eq!(what, "create node 'perm-test'");
        assert_eq!(path.trim_end_matches('/'), root.trim_end_matches('/'), "{e}");
        assert!(detail.contains("InternalError") || detail.contains("InsufficientPermissions"), "{detail}");
        let text = e.to_string();
        assert!(text.contains("permission denied on") && text.contains("same user"), "{text}");
    }

    #[test]
    #[ignore = "run as another user by a_foreign_folder_is_reported_as_permission_denied"]
    fn permission_child() {
        let root = std::env::var("FCELL_PERM_ROOT").expect("FCELL_PERM_ROOT");
        let prefix = std::env::var("FCELL_PERM_PREFIX").expect("FCELL_PERM_PREFIX");
        node_under_a_foreign_folder(&root, &prefix);
    }

    #[test]
    fn a_foreign_folder_is_reported_as_permission_denied() {
        use std::os::unix::fs::{MetadataExt, PermissionsExt};
        let base = format!("/tmp/fcell-test-{}-perm", std::process::id());
        let root = format!("{base}/root/");
        let prefix = format!("fctperm{}_", std::process::id());
        std::fs::create_dir_all(&root).unwrap();
        std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o755)).unwrap();
        let as_root = std::fs::metadata(&root).unwrap().uid() == 0;
        if as_root {
            // Root may write anywhere: the other user is `nobody`, through setpriv.
            std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o700)).unwrap();
            let exe = std::env::current_exe().unwrap();
            let out = std::process::Command::new("setpriv")
                .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
                .arg(&exe)
                .args(["--exact", "ipc::tests::permission_child", "--ignored", "--nocapture", "--test-threads=1"])
                .env("FCELL_PERM_ROOT", &root)
                .env("FCELL_PERM_PREFIX", &prefix)
                .output()
                .expect("setpriv (util-linux) runs the check as nobody");
            let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
            assert!(out.status.success() && text.contains("1 passed"), "{text}");
        } else {
            // Our own folder without write permission stands for another user's.
            std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o500)).unwrap();
            node_under_a_foreign_folder(&root, &prefix);
        }
        // The same folder, writable: no permission problem, the node is created.
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o777)).unwrap();
        let cfg = parse_config(&format!("[global]\nprefix = \"{prefix}\"\nroot-path = \"{root}\"\n"), "test").unwrap();
        assert_eq!(permission_problem(&cfg), None);
        drop(node(&cfg, "perm-test").unwrap());
        remove_private_files(&prefix, &base);
    }

    fn remove_private_files(prefix: &str, dir: &str) {
        for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
        let _ = std::fs::remove_dir_all(dir);
    }
}
