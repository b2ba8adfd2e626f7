-- Scenes, their images and their labels (SPEC §1, §4).
CREATE TABLE scenes (
    id            INTEGER PRIMARY KEY,
    name          TEXT    NOT NULL,
    folder        TEXT    NOT NULL,
    width         INTEGER NOT NULL CHECK (width > 0),
    height        INTEGER NOT NULL CHECK (height > 0),
    depth_scale   REAL    NOT NULL CHECK (depth_scale > 0),
    fx            REAL    NOT NULL CHECK (fx > 0),
    status        TEXT    NOT NULL DEFAULT 'unlabeled'
                  CHECK (status IN ('unlabeled', 'in_progress', 'done')),
    ground_truth  TEXT    NOT NULL DEFAULT 'pending'
                  CHECK (ground_truth IN ('pending', 'ready', 'failed')),
    gt_error      TEXT,
    graspable     INTEGER,
    label_version INTEGER NOT NULL DEFAULT 0,
    created_at    TEXT    NOT NULL DEFAULT (strftime('%Y-%m-%dT%H:%M:%fZ', 'now'))
);
CREATE INDEX scenes_folder ON scenes (folder, name);

-- One row per stored image of a scene; `kind` is one of
-- depth_raw (16-bit PNG units), depth (8-bit display), ir_raw, ir (8-bit), rgb, gt (overlay), mask.
CREATE TABLE images (
    scene_id INTEGER NOT NULL REFERENCES scenes (id) ON DELETE CASCADE,
    kind     TEXT    NOT NULL,
    data     BLOB    NOT NULL,
    PRIMARY KEY (scene_id, kind)
) WITHOUT ROWID;

CREATE TABLE labels (
    id       INTEGER PRIMARY KEY,
    scene_id INTEGER NOT NULL REFERENCES scenes (id) ON DELETE CASCADE,
    position INTEGER NOT NULL,
    class    TEXT    NOT NULL CHECK (class IN ('positive', 'negative')),
    points   TEXT    NOT NULL
);
CREATE INDEX labels_scene ON labels (scene_id, position);
