//! Test set-up: MediaPipe's models (fetched with the repo's script) and the zidane photo
//! (pip download of the ultralytics wheel), both cached under the repo's .cache/.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use sha2::{Digest, Sha256};

const ULTRALYTICS: &str = "ultralytics==8.4.190";
const PHOTO_SHA256: &str = "16d73869e3267a7d4ed00de8e860833bd1657c1b252e94c0c348277adc7b6edb";

/// The workspace root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(cmd: &mut Command, what: &str) {
    let status = cmd.current_dir(repo()).status();
    match status {
        Ok(s) if s.success() => {}
        other => panic!(
            "test set-up failed: {what} ({other:?}); pip and network access to PyPI are needed"
        ),
    }
}

fn fetch_models() -> PathBuf {
    let dir = egopat3d_hands::models_dir(None);
    let dir = if dir.is_absolute() {
        dir
    } else {
        repo().join(dir)
    };
    run(
        Command::new("bash")
            .arg("scripts/fetch-mediapipe-models.sh")
            .arg(&dir),
        "scripts/fetch-mediapipe-models.sh",
    );
    dir
}

fn fetch_photo() -> PathBuf {
    let cache = repo().join(".cache");
    let photo = cache.join("zidane.jpg");
    if !photo.exists() {
        let wheels = cache.join("pip-ultralytics");
        run(
            Command::new("python3")
                .args([
                    "-m",
                    "pip",
                    "download",
                    "--quiet",
                    ULTRALYTICS,
                    "--no-deps",
                    "-d",
                ])
                .arg(&wheels),
            "pip download ultralytics",
        );
        let extract = "import sys, zipfile, glob, os\n\
            w = sorted(glob.glob(os.path.join(sys.argv[1], 'ultralytics-8.4.190-*.whl')))[0]\n\
            open(sys.argv[2] + '.tmp', 'wb').write(zipfile.ZipFile(w).read('ultralytics/assets/zidane.jpg'))\n\
            os.replace(sys.argv[2] + '.tmp', sys.argv[2])";
        run(
            Command::new("python3")
                .arg("-c")
                .arg(extract)
                .arg(&wheels)
                .arg(&photo),
            "extract zidane.jpg",
        );
    }
    let bytes =
        std::fs::read(&photo).unwrap_or_else(|e| panic!("cannot read {}: {e}", photo.display()));
    let digest: String = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(
        digest,
        PHOTO_SHA256,
        "{} is not the expected zidane.jpg",
        photo.display()
    );
    photo
}

/// (models directory, photo path), fetched once per test binary.
pub fn setup() -> &'static (PathBuf, PathBuf) {
    static SETUP: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    SETUP.get_or_init(|| (fetch_models(), fetch_photo()))
}
