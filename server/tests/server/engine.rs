//! The database engine the server tests run on: SQLite files by default, or a throwaway
//! PostgreSQL cluster with `PARACAL_TEST_ENGINE=postgres` (`scripts/test-all` runs the suite
//! once on each).
//!
//! The cluster is made once per test process: `initdb` in a temporary folder, `pg_ctl start`
//! on a free loopback port, trust authentication for the `paracal` superuser; fsync off (a
//! test cluster is thrown away). Each test gets its own new database in it. A watchdog shell
//! stops the cluster and removes its folder when the test process ends. As root (CI),
//! `initdb` and `postgres` run as Debian's `postgres` user, as they refuse to run as root.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::OnceLock;

/// True when the tests run on PostgreSQL.
pub fn postgres() -> bool {
    match std::env::var("PARACAL_TEST_ENGINE").as_deref() {
        Ok("postgres") => true,
        Ok("sqlite") | Err(_) => false,
        Ok(other) => panic!("PARACAL_TEST_ENGINE={other}: use sqlite or postgres"),
    }
}

/// A new empty database for one test: a file in `dir` (SQLite) or a new database of the
/// test cluster (PostgreSQL).
pub fn new_database(dir: &std::path::Path) -> String {
    if postgres() {
        cluster().create_database()
    } else {
        format!("sqlite://{}", dir.join("paracal.db").display())
    }
}

struct Cluster {
    dir: PathBuf,
    port: u16,
    bin: PathBuf,
    next: AtomicU32,
}

fn cluster() -> &'static Cluster {
    static CLUSTER: OnceLock<Cluster> = OnceLock::new();
    CLUSTER.get_or_init(Cluster::start)
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

impl Cluster {
    fn start() -> Cluster {
        let initdb = paracal::backup::pg::tool("initdb").unwrap_or_else(|e| {
            panic!("PARACAL_TEST_ENGINE=postgres needs the PostgreSQL server: {e}")
        });
        // The server's own folder (/usr/local/bin may hold only links to some of them).
        let initdb = std::fs::canonicalize(&initdb).unwrap_or(initdb);
        let bin = initdb.parent().expect("bin folder").to_path_buf();
        let root = is_root();
        let dir = std::env::temp_dir().join(format!("paracal-pg-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("cluster folder");
        if root {
            let ok = Command::new("chown")
                .args(["postgres:postgres"])
                .arg(&dir)
                .status()
                .expect("chown");
            assert!(ok.success(), "chown of {}", dir.display());
        }
        let as_postgres = |program: PathBuf| {
            if root {
                let mut c = Command::new("runuser");
                c.args(["-u", "postgres", "--"]).arg(program);
                c
            } else {
                Command::new(program)
            }
        };
        let data = dir.join("data");
        let out = as_postgres(initdb)
            .args([
                "-A",
                "trust",
                "-U",
                "paracal",
                "--no-sync",
                "-E",
                "UTF8",
                "-D",
            ])
            .arg(&data)
            .output()
            .expect("initdb");
        assert!(
            out.status.success(),
            "initdb: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("free port")
            .port();
        let options = format!(
            "-p {port} -c listen_addresses=127.0.0.1 -c unix_socket_directories={} \
             -c fsync=off -c synchronous_commit=off -c full_page_writes=off \
             -c max_connections=300",
            dir.display()
        );
        let out = as_postgres(bin.join("pg_ctl"))
            .arg("-D")
            .arg(&data)
            .arg("-l")
            .arg(dir.join("log"))
            .args(["-o", &options, "-w", "-t", "60", "start"])
            .output()
            .expect("pg_ctl start");
        assert!(
            out.status.success(),
            "pg_ctl start: {}\n{}",
            String::from_utf8_lossy(&out.stderr),
            std::fs::read_to_string(dir.join("log")).unwrap_or_default()
        );
        // Stops the cluster when this process is gone, however it ends.
        let stop = format!(
            "{}'{}' -D '{}' stop -m immediate",
            if root { "runuser -u postgres -- " } else { "" },
            bin.join("pg_ctl").display(),
            data.display()
        );
        let watchdog = format!(
            "while kill -0 {pid} 2>/dev/null; do sleep 1; done; {stop} >/dev/null 2>&1; \
             rm -rf '{dir}'",
            pid = std::process::id(),
            dir = dir.display()
        );
        // Never waited for: it must outlive this process, to stop the cluster after it.
        #[allow(clippy::zombie_processes)]
        Command::new("sh")
            .args(["-c", &watchdog])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("watchdog");
        Cluster {
            dir,
            port,
            bin,
            next: AtomicU32::new(0),
        }
    }

    fn url(&self, database: &str) -> String {
        format!("postgres://paracal@127.0.0.1:{}/{database}", self.port)
    }

    fn create_database(&self) -> String {
        let name = format!("t{}", self.next.fetch_add(1, Ordering::SeqCst));
        let out = Command::new(self.bin.join("createdb"))
            .args([
                "-h",
                "127.0.0.1",
                "-p",
                &self.port.to_string(),
                "-U",
                "paracal",
            ])
            .arg(&name)
            .output()
            .expect("createdb");
        assert!(
            out.status.success(),
            "createdb {name} in {}: {}",
            self.dir.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        self.url(&name)
    }
}
