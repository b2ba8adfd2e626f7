//! SQLite storage of scenes, images and versioned labels.
//!
//! One file in WAL mode with foreign keys on. The schema lives in `migrations/NNNN_name.sql`,
//! embedded in the binary and applied in order at open, each inside a transaction with its
//! version recorded in `schema_migrations`. Images are BLOBs written in the same transaction
//! as their scene row, so a crash never leaves a scene referencing half-written data.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

use rusqlite::{Connection, OptionalExtension, params};
use serde::Serialize;

use crate::geometry::RotatedRect;
use crate::imaging::{self, DepthImage, ImagingError, IrImage, Limits};
use crate::labels::{Label, LabelClass};

/// The data folder a store lives in unless told otherwise.
pub const DEFAULT_DATA_DIR: &str = "./grasplab-data";

/// The embedded migrations: `(version, name, sql)`, in order.
pub const MIGRATIONS: &[(i64, &str, &str)] = &[(1, "init", include_str!("../migrations/0001_init.sql"))];

/// Errors of the storage layer.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// SQLite failed.
    #[error("database error: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// The data folder could not be created.
    #[error("cannot create data folder {path}: {source}")]
    Io {
        /// The folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// No scene with this id.
    #[error("scene {0} does not exist")]
    NotFound(i64),
    /// The label set changed since the client loaded it.
    #[error("labels of scene {scene} are at version {current}, not {given}")]
    Conflict {
        /// The scene.
        scene: i64,
        /// The version the client sent.
        given: i64,
        /// The stored version.
        current: i64,
    },
    /// A stored row is not what the schema promises.
    #[error("corrupt row: {0}")]
    Corrupt(String),
    /// A stored image does not decode.
    #[error("scene {scene}: stored {kind}: {source}")]
    Image {
        /// The scene.
        scene: i64,
        /// Which image.
        kind: &'static str,
        /// Why it does not decode.
        source: ImagingError,
    },
}

/// The images a scene stores (the `kind` column of `images`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageKind {
    /// The depth as uploaded, 16-bit PNG of units.
    DepthRaw,
    /// The depth for display, 8-bit grey.
    Depth,
    /// The IR as uploaded.
    IrRaw,
    /// The IR for display, 8-bit grey.
    Ir,
    /// The RGB image.
    Rgb,
    /// The noise-free depth of a synthetic scene, 16-bit PNG of units.
    DepthClean,
    /// The ground-truth mask, 8-bit (SPEC §3).
    Mask,
    /// The ground-truth overlay.
    Gt,
}

impl ImageKind {
    /// The name stored in the `kind` column.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::DepthRaw => "depth_raw",
            Self::Depth => "depth",
            Self::IrRaw => "ir_raw",
            Self::Ir => "ir",
            Self::Rgb => "rgb",
            Self::DepthClean => "depth_clean",
            Self::Mask => "mask",
            Self::Gt => "gt",
        }
    }

    /// The kind served as `GET /api/scenes/{id}/{file}`: `ir.png`, `depth.png`, `rgb.png`,
    /// `gt.png`, `mask.png` and `depth.raw.png`.
    pub fn from_file_name(file: &str) -> Option<Self> {
        Some(match file {
            "ir.png" => Self::Ir,
            "depth.png" => Self::Depth,
            "rgb.png" => Self::Rgb,
            "gt.png" => Self::Gt,
            "mask.png" => Self::Mask,
            "depth.raw.png" => Self::DepthRaw,
            _ => return None,
        })
    }
}

/// A stored scene's depth and IR, decoded for computation.
#[derive(Debug, Clone)]
pub struct SceneImages {
    /// Depth.
    pub depth: DepthImage,
    /// IR, if the scene has it.
    pub ir: Option<IrImage>,
}

type Result<T> = std::result::Result<T, StoreError>;

/// Per-scene annotation status, set by the annotator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneStatus {
    /// No work yet.
    Unlabeled,
    /// Partly labelled.
    InProgress,
    /// Finished.
    Done,
}

impl SceneStatus {
    fn as_str(self) -> &'static str {
        match self {
            Self::Unlabeled => "unlabeled",
            Self::InProgress => "in_progress",
            Self::Done => "done",
        }
    }
    fn parse(s: &str) -> Option<Self> {
        match s {
            "unlabeled" => Some(Self::Unlabeled),
            "in_progress" => Some(Self::InProgress),
            "done" => Some(Self::Done),
            _ => None,
        }
    }
}

/// State of a scene's ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum GroundTruthState {
    /// Queued or running.
    Pending,
    /// Mask and overlay are stored.
    Ready,
    /// The processor failed (see `gt_error`).
    Failed,
}

/// A scene as the API shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneInfo {
    /// Id.
    pub id: i64,
    /// Display name.
    pub name: String,
    /// Folder in the scene tree.
    pub folder: String,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Metres per depth unit.
    pub depth_scale: f64,
    /// Focal length in pixels.
    pub fx: f64,
    /// Channels present: `depth`, and `ir`, `rgb` if uploaded.
    pub channels: Vec<String>,
    /// Ground-truth state.
    pub ground_truth: GroundTruthState,
    /// Why the ground truth failed, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ground_truth_error: Option<String>,
    /// Graspable pixels once the ground truth is ready.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub graspable_pixels: Option<i64>,
    /// Number of labels.
    pub label_count: i64,
    /// Version of the label set (0 before the first save).
    pub label_version: i64,
    /// Annotation status.
    pub status: SceneStatus,
}

/// A scene to insert, already validated, with its images encoded.
#[derive(Debug, Clone)]
pub struct NewScene {
    /// Display name.
    pub name: String,
    /// Folder.
    pub folder: String,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Metres per unit.
    pub depth_scale: f64,
    /// Focal length.
    pub fx: f64,
    /// `(kind, bytes)` pairs, at least `DepthRaw` and `Depth`.
    pub images: Vec<(ImageKind, Vec<u8>)>,
    /// Labels to store with it (version 1 if any).
    pub labels: Vec<Label>,
}

/// The ground-truth images `(kind, png)` and the graspable pixel count, or why it failed.
pub type GroundTruthOutcome = std::result::Result<(Vec<(ImageKind, Vec<u8>)>, i64), String>;

/// A stored label with its id.
pub type StoredLabel = (i64, Label);

/// The SQLite store. Cheap to share behind an `Arc`; calls block, so async code runs them
/// on the blocking pool.
pub struct Store {
    conn: Mutex<Connection>,
}

/// A stored image may be as large as its scene, whatever the server's upload limits are now.
fn scene_limits(scene: &SceneInfo) -> Limits {
    Limits { max_width: scene.width, max_height: scene.height }
}

/// Copies the store of data folder `data` to the file `out` with SQLite's online backup: safe
/// while a server writes to it (the copy is one consistent snapshot). `out` must not exist.
/// Restore by stopping the server and putting the file in place as `DATA/grasplab.sqlite`.
pub fn backup(data: &Path, out: &Path) -> Result<()> {
    let src = data.join("grasplab.sqlite");
    if !src.exists() {
        return Err(StoreError::Io {
            path: src,
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no grasplab.sqlite in the data folder"),
        });
    }
    if out.exists() {
        return Err(StoreError::Io {
            path: out.into(),
            source: std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "the backup file exists; refusing to overwrite",
            ),
        });
    }
    let conn = Connection::open_with_flags(&src, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)?;
    conn.busy_timeout(std::time::Duration::from_secs(5))?;
    conn.backup(rusqlite::MAIN_DB, out, None::<fn(rusqlite::backup::Progress)>)?;
    Ok(())
}

impl Store {
    /// Opens (creating if needed) `DATA/grasplab.sqlite` and applies pending migrations.
    pub fn open_dir(data: &Path) -> Result<Self> {
        std::fs::create_dir_all(data).map_err(|source| StoreError::Io { path: data.into(), source })?;
        Self::open(&data.join("grasplab.sqlite"))
    }

    /// Opens the database file and applies pending migrations.
    pub fn open(path: &Path) -> Result<Self> {
        let mut conn = Connection::open(path)?;
        conn.pragma_update(None, "journal_mode", "WAL")?;
        conn.pragma_update(None, "foreign_keys", true)?;
        // WAL with synchronous=FULL: an answered save survives power loss.
        conn.pragma_update(None, "synchronous", "FULL")?;
        conn.busy_timeout(std::time::Duration::from_secs(5))?;
        migrate(&mut conn)?;
        Ok(Self { conn: Mutex::new(conn) })
    }

    /// Runs `PRAGMA integrity_check`; `Ok(())` when SQLite answers `ok`, else its findings.
    pub fn integrity_check(&self) -> Result<std::result::Result<(), String>> {
        let conn = self.conn();
        let mut stmt = conn.prepare("PRAGMA integrity_check")?;
        let rows: Vec<String> = stmt.query_map([], |r| r.get(0))?.collect::<rusqlite::Result<_>>()?;
        Ok(if rows == ["ok"] { Ok(()) } else { Err(rows.join("; ")) })
    }

    fn conn(&self) -> MutexGuard<'_, Connection> {
        // A panic while holding the lock cannot leave SQLite inconsistent (transactions roll
        // back on drop), so a poisoned lock is safe to reuse.
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The highest applied migration version.
    pub fn schema_version(&self) -> Result<i64> {
        Ok(self.conn().query_row("SELECT COALESCE(MAX(version), 0) FROM schema_migrations", [], |r| r.get(0))?)
    }

    /// Inserts a scene, its images and labels in one transaction.
    pub fn insert_scene(&self, s: &NewScene) -> Result<SceneInfo> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        tx.execute(
            "INSERT INTO scenes (name, folder, width, height, depth_scale, fx, label_version)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            params![s.name, s.folder, s.width, s.height, s.depth_scale, s.fx, i64::from(!s.labels.is_empty())],
        )?;
        let id = tx.last_insert_rowid();
        for (kind, data) in &s.images {
            tx.execute(
                "INSERT INTO images (scene_id, kind, data) VALUES (?1, ?2, ?3)",
                params![id, kind.as_str(), data],
            )?;
        }
        insert_labels(&tx, id, &s.labels)?;
        tx.commit()?;
        drop(conn);
        self.scene(id)
    }

    /// One scene.
    pub fn scene(&self, id: i64) -> Result<SceneInfo> {
        let conn = self.conn();
        let mut rows = scene_rows(&conn, Some(id))?;
        rows.pop().ok_or(StoreError::NotFound(id))
    }

    /// All scenes, ordered by folder then name.
    pub fn scenes(&self) -> Result<Vec<SceneInfo>> {
        scene_rows(&self.conn(), None)
    }

    /// Deletes a scene with its images and labels.
    pub fn delete_scene(&self, id: i64) -> Result<()> {
        let n = self.conn().execute("DELETE FROM scenes WHERE id = ?1", [id])?;
        if n == 0 {
            return Err(StoreError::NotFound(id));
        }
        Ok(())
    }

    /// A stored image of a scene; `Ok(None)` if the scene exists but lacks it.
    pub fn image(&self, id: i64, kind: ImageKind) -> Result<Option<Vec<u8>>> {
        let kind = kind.as_str();
        let conn = self.conn();
        let data: Option<Vec<u8>> = conn
            .query_row("SELECT data FROM images WHERE scene_id = ?1 AND kind = ?2", params![id, kind], |r| r.get(0))
            .optional()?;
        if data.is_none() {
            let exists: bool =
                conn.query_row("SELECT EXISTS(SELECT 1 FROM scenes WHERE id = ?1)", [id], |r| r.get(0))?;
            if !exists {
                return Err(StoreError::NotFound(id));
            }
        }
        Ok(data)
    }

    /// A stored depth image (`DepthRaw` or `DepthClean`) decoded in the scene's units.
    fn stored_depth(&self, scene: &SceneInfo, kind: ImageKind) -> Result<Option<DepthImage>> {
        let Some(png) = self.image(scene.id, kind)? else { return Ok(None) };
        imaging::decode_depth(&png, scene.depth_scale, scene_limits(scene))
            .map(Some)
            .map_err(|source| StoreError::Image { scene: scene.id, kind: kind.as_str(), source })
    }

    /// Whether the scene holds an image of this kind, without reading it.
    pub fn has_image(&self, id: i64, kind: ImageKind) -> Result<bool> {
        let conn = self.conn();
        Ok(conn.query_row(
            "SELECT EXISTS(SELECT 1 FROM images WHERE scene_id = ?1 AND kind = ?2)",
            params![id, kind.as_str()],
            |r| r.get(0),
        )?)
    }

    /// The scene's depth as uploaded, decoded.
    pub fn depth(&self, scene: &SceneInfo) -> Result<DepthImage> {
        self.stored_depth(scene, ImageKind::DepthRaw)?
            .ok_or_else(|| StoreError::Corrupt(format!("scene {} has no depth", scene.id)))
    }

    /// The scene's depth and IR as uploaded, decoded (with the same-size check of an upload).
    pub fn scene_images(&self, scene: &SceneInfo) -> Result<SceneImages> {
        let raw = self
            .image(scene.id, ImageKind::DepthRaw)?
            .ok_or_else(|| StoreError::Corrupt(format!("scene {} has no depth", scene.id)))?;
        let ir = self.image(scene.id, ImageKind::IrRaw)?;
        let (depth, ir) = imaging::decode_depth_ir(&raw, ir.as_deref(), scene.depth_scale, scene_limits(scene))
            .map_err(|source| StoreError::Image { scene: scene.id, kind: "depth and ir", source })?;
        Ok(SceneImages { depth, ir })
    }

    /// The noise-free depth of a scene, if it has one (synthetic scenes).
    pub fn clean_depth(&self, scene: &SceneInfo) -> Result<Option<DepthImage>> {
        self.stored_depth(scene, ImageKind::DepthClean)
    }

    /// Records the ground truth: its images and graspable count, or the failure.
    pub fn set_ground_truth(&self, id: i64, outcome: GroundTruthOutcome) -> Result<()> {
        let mut conn = self.conn();
        let tx = conn.transaction()?;
        let n = match &outcome {
            Ok((images, graspable)) => {
                for (kind, data) in images {
                    tx.execute(
                        "INSERT OR REPLACE INTO images (scene_id, kind, data) VALUES (?1, ?2, ?3)",
                        params![id, kind.as_str(), data],
                    )?;
                }
                tx.execute(
                    "UPDATE scenes SET ground_truth = 'ready', gt_error = NULL, graspable = ?2 WHERE id = ?1",
                    params![id, graspable],
                )?
            }
            Err(e) => {
                tx.execute("UPDATE scenes SET ground_truth = 'failed', gt_error = ?2 WHERE id = ?1", params![id, e])?
            }
        };
        if n == 0 {
            return Err(StoreError::NotFound(id));
        }
        tx.commit()?;
        Ok(())
    }

    /// Ids of scenes whose ground truth is still pending (e.g. after a restart).
    pub fn pending_ground_truth(&self) -> Result<Vec<i64>> {
        let conn = self.conn();
        let mut st = conn.prepare("SELECT id FROM scenes WHERE ground_truth = 'pending' ORDER BY id")?;
        let ids = st.query_map([], |r| r.get(0))?.collect::<rusqlite::Result<Vec<i64>>>()?;
        Ok(ids)
    }

    /// The label set of a scene and its version.
    pub fn labels(&self, id: i64) -> Result<(i64, Vec<StoredLabel>)> {
        let conn = self.conn();
        let version: i64 = conn
            .query_row("SELECT label_version FROM scenes WHERE id = ?1", [id], |r| r.get(0))
            .optional()?
            .ok_or(StoreError::NotFound(id))?;
        Ok((version, read_labels(&conn, id)?))
    }

    /// Replaces the label set atomically if `expected` is the stored version; returns the
    /// new version and labels. A stale version is a [`StoreError::Conflict`].
    pub fn replace_labels(&self, id: i64, expected: i64, labels: &[Label]) -> Result<(i64, Vec<StoredLabel>)> {
        let mut conn = self.conn();
        // IMMEDIATE: take the write lock before reading the version, so two savers serialise.
        let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let current: i64 = tx
            .query_row("SELECT label_version FROM scenes WHERE id = ?1", [id], |r| r.get(0))
            .optional()?
            .ok_or(StoreError::NotFound(id))?;
        if current != expected {
            return Err(StoreError::Conflict { scene: id, given: expected, current });
        }
        tx.execute("DELETE FROM labels WHERE scene_id = ?1", [id])?;
        insert_labels(&tx, id, labels)?;
        let version = current + 1;
        tx.execute("UPDATE scenes SET label_version = ?2 WHERE id = ?1", params![id, version])?;
        let stored = read_labels(&tx, id)?;
        tx.commit()?;
        Ok((version, stored))
    }

    /// Appends labels (an import) and bumps the version.
    pub fn append_labels(&self, id: i64, labels: &[Label]) -> Result<(i64, Vec<StoredLabel>)> {
        let mut conn = self.conn();
        let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let n = tx.execute("UPDATE scenes SET label_version = label_version + 1 WHERE id = ?1", [id])?;
        if n == 0 {
            return Err(StoreError::NotFound(id));
        }
        insert_labels(&tx, id, labels)?;
        let version: i64 = tx.query_row("SELECT label_version FROM scenes WHERE id = ?1", [id], |r| r.get(0))?;
        let stored = read_labels(&tx, id)?;
        tx.commit()?;
        Ok((version, stored))
    }

    /// Sets the annotation status.
    pub fn set_status(&self, id: i64, status: SceneStatus) -> Result<SceneInfo> {
        let n = self.conn().execute("UPDATE scenes SET status = ?2 WHERE id = ?1", params![id, status.as_str()])?;
        if n == 0 {
            return Err(StoreError::NotFound(id));
        }
        self.scene(id)
    }
}

fn migrate(conn: &mut Connection) -> Result<()> {
    conn.execute_batch(
        "CREATE TABLE IF NOT EXISTS schema_migrations (
             version INTEGER PRIMARY KEY, name TEXT NOT NULL,
             applied_at TEXT NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now')))",
    )?;
    for &(version, name, sql) in MIGRATIONS {
        let tx = conn.transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)?;
        let done: bool =
            tx.query_row("SELECT EXISTS(SELECT 1 FROM schema_migrations WHERE version = ?1)", [version], |r| r.get(0))?;
        if !done {
            tx.execute_batch(sql)?;
            tx.execute("INSERT INTO schema_migrations (version, name) VALUES (?1, ?2)", params![version, name])?;
        }
        tx.commit()?;
    }
    Ok(())
}

/// Inserts labels after the scene's existing ones, keeping their order.
fn insert_labels(conn: &Connection, scene: i64, labels: &[Label]) -> Result<()> {
    let start: i64 =
        conn.query_row("SELECT COALESCE(MAX(position) + 1, 0) FROM labels WHERE scene_id = ?1", [scene], |r| r.get(0))?;
    let mut st =
        conn.prepare_cached("INSERT INTO labels (scene_id, position, class, points) VALUES (?1, ?2, ?3, ?4)")?;
    for (i, l) in labels.iter().enumerate() {
        let pts = serde_json::to_string(&l.rect.points).map_err(|e| StoreError::Corrupt(e.to_string()))?;
        st.execute(params![scene, start + i as i64, l.class.as_str(), pts])?;
    }
    Ok(())
}

fn read_labels(conn: &Connection, scene: i64) -> Result<Vec<StoredLabel>> {
    let mut st = conn.prepare_cached("SELECT id, class, points FROM labels WHERE scene_id = ?1 ORDER BY position")?;
    let rows = st.query_map([scene], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?)))?;
    let mut out = Vec::new();
    for row in rows {
        let (id, class, pts) = row?;
        let class =
            LabelClass::parse(&class).ok_or_else(|| StoreError::Corrupt(format!("label {id} class {class}")))?;
        let points: [[f64; 2]; 4] =
            serde_json::from_str(&pts).map_err(|e| StoreError::Corrupt(format!("label {id} points: {e}")))?;
        out.push((id, Label { class, rect: RotatedRect { points } }));
    }
    Ok(out)
}

fn scene_rows(conn: &Connection, id: Option<i64>) -> Result<Vec<SceneInfo>> {
    let sql = "SELECT s.id, s.name, s.folder, s.width, s.height, s.depth_scale, s.fx, s.status,
                      s.ground_truth, s.gt_error, s.graspable, s.label_version,
                      (SELECT COUNT(*) FROM labels l WHERE l.scene_id = s.id),
                      EXISTS(SELECT 1 FROM images i WHERE i.scene_id = s.id AND i.kind = 'ir'),
                      EXISTS(SELECT 1 FROM images i WHERE i.scene_id = s.id AND i.kind = 'rgb')
               FROM scenes s WHERE (?1 IS NULL OR s.id = ?1) ORDER BY s.folder, s.name, s.id";
    let mut st = conn.prepare_cached(sql)?;
    let rows = st.query_map([id], |r| {
        let status: String = r.get(7)?;
        let gt: String = r.get(8)?;
        let (has_ir, has_rgb): (bool, bool) = (r.get(13)?, r.get(14)?);
        let mut channels = vec!["depth".to_string()];
        if has_ir {
            channels.push("ir".into());
        }
        if has_rgb {
            channels.push("rgb".into());
        }
        Ok((
            SceneInfo {
                id: r.get(0)?,
                name: r.get(1)?,
                folder: r.get(2)?,
                width: r.get(3)?,
                height: r.get(4)?,
                depth_scale: r.get(5)?,
                fx: r.get(6)?,
                channels,
                ground_truth: GroundTruthState::Pending,
                ground_truth_error: r.get(9)?,
                graspable_pixels: r.get(10)?,
                label_version: r.get(11)?,
                label_count: r.get(12)?,
                status: SceneStatus::Unlabeled,
            },
            status,
            gt,
        ))
    })?;
    let mut out = Vec::new();
    for row in rows {
        let (mut s, status, gt) = row?;
        s.status = SceneStatus::parse(&status).ok_or_else(|| StoreError::Corrupt(format!("status {status}")))?;
        s.ground_truth = match gt.as_str() {
            "pending" => GroundTruthState::Pending,
            "ready" => GroundTruthState::Ready,
            "failed" => GroundTruthState::Failed,
            other => return Err(StoreError::Corrupt(format!("ground_truth {other}"))),
        };
        out.push(s);
    }
    Ok(out)
}
