//! Reading: the YAML file and its PGM or PNG image into a raster.

use super::*;

/// How pixel values become occupancy (the YAML `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum MapMode {
    /// Three classes by the two thresholds.
    Trinary,
    /// Like trinary, translucent pixels unknown, values between the thresholds unknown here.
    Scale,
    /// Pixel values are occupancy percentages (0–100), others unknown.
    Raw,
}

/// The fields of a map_server YAML file, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// The image path as written in the file.
    pub image: String,
    /// The image path resolved against the YAML's folder.
    pub image_path: PathBuf,
    /// Metres per pixel.
    pub resolution: f64,
    /// `[x, y, yaw]` of the lower-left pixel corner.
    pub origin: [f64; 3],
    /// Whether dark pixels are free.
    pub negate: bool,
    /// Occupancy above which a pixel is occupied.
    pub occupied_thresh: f64,
    /// Occupancy below which a pixel is free.
    pub free_thresh: f64,
    /// The interpretation mode.
    pub mode: MapMode,
}

/// Threshold written by [`write_map_server`] (and the reader's default) for occupied.
pub const WRITE_OCCUPIED_THRESH: f64 = 0.65;
/// Free threshold written by [`write_map_server`]: 0.196, the classic ROS value, below
/// the occupancy 50/255 ≈ 0.19608 of the unknown shade 205.
pub const WRITE_FREE_THRESH: f64 = 0.196;
/// The reader's default free threshold when the YAML has none (Nav2's `map_saver` default).
pub const DEFAULT_FREE_THRESH: f64 = 0.25;

/// A YAML value as the map file may hold it (enough to check each field's type).
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum YVal {
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Seq(Vec<YVal>),
    Map(BTreeMap<String, YVal>),
    Null(()),
}

impl YVal {
    fn describe(&self) -> String {
        match self {
            YVal::Bool(b) => format!("the boolean {b}"),
            YVal::Int(i) => format!("the integer {i}"),
            YVal::Float(f) => format!("the number {f}"),
            YVal::Str(s) => format!("the string `{s}`"),
            YVal::Seq(v) => format!("a list of {} items", v.len()),
            YVal::Map(m) => format!("a mapping of {} keys", m.len()),
            YVal::Null(()) => "null".into(),
        }
    }

    fn number(&self) -> Option<f64> {
        match self {
            YVal::Int(i) => Some(*i as f64),
            YVal::Float(f) => Some(*f),
            _ => None,
        }
    }
}

/// Parse and validate a map_server YAML text; `path` names the file in errors and
/// anchors a relative image path. Errors are `FILE: field: reason`.
pub fn parse_map_yaml(text: &str, path: &Path) -> Result<MapYaml, EvalError> {
    let file = path.display().to_string();
    let bad = |field: &str, msg: String| EvalError::file(&file, format!("{field}: {msg}"));
    let doc: BTreeMap<String, YVal> = serde_saphyr::from_str(text).map_err(|e| {
        let msg = e.to_string();
        let first = msg.lines().next().unwrap_or("").to_string();
        EvalError::file(&file, format!("not a map_server YAML mapping: {first}"))
    })?;
    let num = |field: &str, default: Option<f64>| -> Result<f64, EvalError> {
        match doc.get(field) {
            None | Some(YVal::Null(())) => {
                default.ok_or_else(|| bad(field, "missing (a required field)".into()))
            }
            Some(v) => match v.number() {
                Some(x) if x.is_finite() => Ok(x),
                _ => Err(bad(
                    field,
                    format!("expected a finite number, got {}", v.describe()),
                )),
            },
        }
    };
    let image = match doc.get("image") {
        Some(YVal::Str(s)) if !s.trim().is_empty() => s.clone(),
        Some(YVal::Str(_)) => return Err(bad("image", "is empty".into())),
        None | Some(YVal::Null(())) => {
            return Err(bad("image", "missing (a required field)".into()));
        }
        Some(v) => {
            return Err(bad(
                "image",
                format!("expected a file name, got {}", v.describe()),
            ));
        }
    };
    let resolution = num("resolution", None)?;
    if resolution <= 0.0 {
        return Err(bad(
            "resolution",
            format!("must be a positive number of metres per pixel, got {resolution}"),
        ));
    }
    let origin = match doc.get("origin") {
        None | Some(YVal::Null(())) => {
            return Err(bad("origin", "missing (a required field)".into()));
        }
        Some(YVal::Seq(v)) if v.len() == 3 => {
            let mut o = [0.0; 3];
            for (i, x) in v.iter().enumerate() {
                o[i] = match x.number() {
                    Some(n) if n.is_finite() => n,
                    _ => {
                        return Err(bad(
                            &format!("origin[{i}]"),
                            format!("expected a finite number, got {}", x.describe()),
                        ));
                    }
                };
            }
            o
        }
        Some(v) => {
            return Err(bad(
                "origin",
                format!(
                    "expected a list [x, y, yaw] of 3 numbers, got {}",
                    v.describe()
                ),
            ));
        }
    };
    if origin[2].abs() > 1e-12 {
        return Err(bad(
            "origin[2]",
            format!(
                "a nonzero yaw ({}) is not supported: rotate the image so that the map is axis-aligned and set the yaw to 0",
                origin[2]
            ),
        ));
    }
    let negate = match doc.get("negate") {
        None | Some(YVal::Null(())) => false,
        Some(YVal::Bool(b)) => *b,
        Some(YVal::Int(i)) => *i != 0,
        Some(v) => {
            return Err(bad(
                "negate",
                format!("expected 0, 1 or a boolean, got {}", v.describe()),
            ));
        }
    };
    let occupied_thresh = num("occupied_thresh", Some(WRITE_OCCUPIED_THRESH))?;
    let free_thresh = num("free_thresh", Some(DEFAULT_FREE_THRESH))?;
    for (f, v) in [
        ("occupied_thresh", occupied_thresh),
        ("free_thresh", free_thresh),
    ] {
        if !(0.0..=1.0).contains(&v) {
            return Err(bad(f, format!("must be in [0, 1], got {v}")));
        }
    }
    if free_thresh >= occupied_thresh {
        return Err(bad(
            "free_thresh",
            format!("must be below occupied_thresh ({occupied_thresh}), got {free_thresh}"),
        ));
    }
    let mode = match doc.get("mode") {
        None | Some(YVal::Null(())) => MapMode::Trinary,
        Some(YVal::Str(s)) => match s.as_str() {
            "trinary" => MapMode::Trinary,
            "scale" => MapMode::Scale,
            "raw" => MapMode::Raw,
            other => {
                return Err(bad(
                    "mode",
                    format!("`{other}` is not one of trinary, scale, raw"),
                ));
            }
        },
        Some(v) => {
            return Err(bad(
                "mode",
                format!("expected trinary, scale or raw, got {}", v.describe()),
            ));
        }
    };
    let img = Path::new(&image);
    let image_path = if img.is_absolute() {
        img.to_path_buf()
    } else {
        path.parent().unwrap_or(Path::new("")).join(img)
    };
    Ok(MapYaml {
        image,
        image_path,
        resolution,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// Read a map_server map: the YAML at `yaml_path` and its image, classified per the
/// module documentation. Errors name the file and the fault (a missing or unreadable
/// YAML or image, a bad field). `O(pixels)`.
pub fn read_map_server(yaml_path: &Path) -> Result<(MapYaml, OccupancyRaster), EvalError> {
    let file = yaml_path.display().to_string();
    let text = std::fs::read_to_string(yaml_path)
        .map_err(|e| EvalError::file(&file, format!("cannot read: {e}")))?;
    let y = parse_map_yaml(&text, yaml_path)?;
    let ifile = y.image_path.display().to_string();
    if !y.image_path.exists() {
        return Err(EvalError::file(
            &ifile,
            format!("image not found (the `image` field of {file})"),
        ));
    }
    let img = image::io::Reader::open(&y.image_path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| EvalError::file(&ifile, format!("cannot read: {e}")))?
        .decode()
        .map_err(|e| {
            EvalError::file(&ifile, format!("unreadable image (PGM P2/P5 or PNG): {e}"))
        })?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let mut raster =
        OccupancyRaster::new([y.origin[0], y.origin[1]], y.resolution, w, h, Occ::Unknown)
            .map_err(|e| EvalError::file(&ifile, e.to_string()))?;
    let has_alpha = img.color().has_alpha();
    let rgba = img.to_rgba16();
    const MAX: f64 = 65535.0;
    for (x, yy, px) in rgba.enumerate_pixels() {
        let [r, g, b, a] = px.0.map(f64::from);
        let shade = if y.mode == MapMode::Trinary && has_alpha {
            (r + g + b + a) / (4.0 * MAX)
        } else {
            (r + g + b) / (3.0 * MAX)
        };
        let occ = if y.negate { shade } else { 1.0 - shade };
        let classify = |p: f64| {
            if p > y.occupied_thresh {
                Occ::Occupied
            } else if p < y.free_thresh {
                Occ::Free
            } else {
                Occ::Unknown
            }
        };
        let v = match y.mode {
            MapMode::Trinary => classify(occ),
            MapMode::Scale if has_alpha && a < MAX => Occ::Unknown,
            MapMode::Scale => classify(occ),
            MapMode::Raw => {
                let v = (shade * 255.0).round();
                if v <= 100.0 {
                    classify(v / 100.0)
                } else {
                    Occ::Unknown
                }
            }
        };
        raster.set(x as usize, h - 1 - yy as usize, v);
    }
    Ok((y, raster))
}
