//! Writing a raster as `NAME.yaml` + `NAME.pgm`, as `map_saver` does.

use super::*;

/// Write `yaml_path` and, beside it, its image (the same name with extension `.pgm`):
/// see [`OccupancyRaster::to_yaml`] and [`OccupancyRaster::to_pgm`]. Each file goes to a
/// temporary file in the same folder first and is renamed into place only when both
/// were written. Errors name the file.
pub fn write_map_server(yaml_path: &Path, raster: &OccupancyRaster) -> Result<(), EvalError> {
    let pgm_path = yaml_path.with_extension("pgm");
    if pgm_path == yaml_path {
        return Err(EvalError::file(
            yaml_path.display(),
            "the map YAML must not have the extension .pgm",
        ));
    }
    let image_name = pgm_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| EvalError::file(yaml_path.display(), "not a file name"))?;
    let files = [
        (
            yaml_path.to_path_buf(),
            raster.to_yaml(&image_name).into_bytes(),
        ),
        (pgm_path, raster.to_pgm()),
    ];
    let tmp = |p: &Path| {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        p.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
    };
    for (p, bytes) in &files {
        if let Err(e) = std::fs::write(tmp(p), bytes) {
            for (q, _) in &files {
                let _ = std::fs::remove_file(tmp(q));
            }
            return Err(EvalError::file(p.display(), format!("cannot write: {e}")));
        }
    }
    for (p, _) in &files {
        std::fs::rename(tmp(p), p)
            .map_err(|e| EvalError::file(p.display(), format!("cannot write: {e}")))?;
    }
    Ok(())
}
