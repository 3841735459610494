//! A raster as a world: obstacle rectangles, landmarks and the start pose, checked.

use super::*;

/// Read a landmark list `[{"id", "x", "y", "radius"}, ...]` (JSON). Errors name the file
/// and serde's line and column; values are checked with the world (see [`map_world`]).
pub fn load_landmarks(path: &Path) -> Result<Vec<Landmark>, EvalError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| EvalError::file(&file, format!("cannot read: {e}")))?;
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct L {
        id: u32,
        x: f64,
        y: f64,
        radius: f64,
    }
    let v: Vec<L> = serde_json::from_str(&text).map_err(|e| {
        EvalError::file(
            &file,
            format!("expected a JSON list of {{\"id\", \"x\", \"y\", \"radius\"}}: {e}"),
        )
    })?;
    Ok(v.into_iter()
        .map(|l| Landmark {
            id: l.id,
            x: l.x,
            y: l.y,
            radius: l.radius,
        })
        .collect())
}

/// The landmark list of a world in the format [`load_landmarks`] reads.
pub fn landmarks_json(world: &World) -> String {
    serde_json::to_string_pretty(&world.landmarks).unwrap_or_else(|_| "[]".into())
}

/// Parse a start pose `X,Y,THETA` (metres, metres, radians). Errors name the fault.
pub fn parse_start(text: &str) -> Result<Pose, EvalError> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(EvalError::param(
            "start",
            format!("expected X,Y,THETA (three numbers separated by commas), got `{text}`"),
        ));
    }
    let mut v = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        v[i] = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| EvalError::param("start", format!("`{p}` is not a finite number")))?;
    }
    Ok(Pose {
        x: v[0],
        y: v[1],
        theta: v[2],
    })
}

/// Turn a raster into a world (see the module documentation): obstacle cells as
/// rectangle polygons, bounds = the grid's extent, default robot and sensor. The start
/// and the landmark centres are checked against the raster: the error names the cell
/// (as an image pixel, column and row from the top) and whether it is occupied or
/// unknown. `source` names the map in errors. `O(cells + L)`.
pub fn world_from_raster(
    raster: &OccupancyRaster,
    name: &str,
    landmarks: Vec<Landmark>,
    start: Pose,
    source: &str,
) -> Result<World, EvalError> {
    let r = raster;
    for (k, l) in landmarks.iter().enumerate() {
        if !(l.x.is_finite() && l.y.is_finite() && l.radius.is_finite() && l.radius > 0.0) {
            return Err(EvalError::file(
                source,
                format!(
                    "landmarks[{k}] (id {}): needs a finite centre and a positive radius",
                    l.id
                ),
            ));
        }
        if let Some((c, rw)) = r.cell_of(l.x, l.y) {
            let v = r.cells[rw * r.width + c];
            if v.is_obstacle() {
                return Err(EvalError::file(
                    source,
                    format!(
                        "landmarks[{k}] (id {}): centre ({}, {}) is in an {} cell ({}); a landmark is a cylinder of its own: mark its cells free in the map",
                        l.id,
                        l.x,
                        l.y,
                        v.name(),
                        r.pixel_name(c, rw)
                    ),
                ));
            }
        }
    }
    check_start(r, &start, RobotSpec::default().radius, source)?;
    let obstacles = r
        .obstacle_rectangles()
        .into_iter()
        .map(|b| crate::world::Obstacle {
            polygon: vec![[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]],
        })
        .collect();
    let world = World {
        name: name.to_string(),
        bounds: r.bounds(),
        landmarks,
        obstacles,
        start,
        robot: RobotSpec::default(),
        sensor: SensorSpec::default(),
    };
    world
        .validate()
        .map_err(|e| EvalError::file(source, e.to_string()))?;
    Ok(world)
}

/// The start's cell and the cells the robot disc overlaps must be free.
pub(super) fn check_start(
    r: &OccupancyRaster,
    start: &Pose,
    radius: f64,
    source: &str,
) -> Result<(), EvalError> {
    let pixel = |col: usize, row: usize| r.pixel_name(col, row);
    let Some((c, rw)) = r.cell_of(start.x, start.y) else {
        let b = r.bounds();
        return Err(EvalError::file(
            source,
            format!(
                "start ({}, {}) is outside the map [{}, {}] × [{}, {}]",
                start.x, start.y, b[0], b[2], b[1], b[3]
            ),
        ));
    };
    let v = r.cells[rw * r.width + c];
    if v.is_obstacle() {
        return Err(EvalError::file(
            source,
            format!(
                "start ({}, {}) is in an {} cell ({})",
                start.x,
                start.y,
                v.name(),
                pixel(c, rw)
            ),
        ));
    }
    if let Some((c0, r0, c1, r1)) = r.cell_range(
        start.x - radius,
        start.y - radius,
        start.x + radius,
        start.y + radius,
    ) {
        for row in r0..=r1 {
            for col in c0..=c1 {
                let v = r.cells[row * r.width + col];
                if !v.is_obstacle() {
                    continue;
                }
                let s = r.cell_square(col, row);
                let dx = (s[0] - start.x).max(start.x - s[2]).max(0.0);
                let dy = (s[1] - start.y).max(start.y - s[3]).max(0.0);
                if dx.hypot(dy) < radius {
                    return Err(EvalError::file(
                        source,
                        format!(
                            "start ({}, {}): the robot disc (radius {radius} m) overlaps an {} cell ({})",
                            start.x,
                            start.y,
                            v.name(),
                            pixel(col, row)
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Load a map_server map as a world: [`read_map_server`], the landmarks of
/// `landmarks` (none when `None`), the start pose, then [`world_from_raster`]; the
/// world is named after the YAML file's stem. Errors name the file and the fault.
pub fn map_world(
    yaml_path: &Path,
    landmarks: Option<&Path>,
    start: Pose,
) -> Result<World, EvalError> {
    let (_, raster) = read_map_server(yaml_path)?;
    let lms = match landmarks {
        Some(p) => load_landmarks(p)?,
        None => Vec::new(),
    };
    let name = yaml_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "map".into());
    world_from_raster(&raster, &name, lms, start, &yaml_path.display().to_string())
}

/// Whether a world argument names a map_server YAML file (extension `.yaml` or `.yml`).
pub fn is_map_yaml(spec: &str) -> bool {
    let ext = Path::new(spec)
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    matches!(ext.as_deref(), Some("yaml" | "yml"))
}
