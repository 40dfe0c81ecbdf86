//! The disk cache: frame packs and landmark entries, round trips and half-written entries.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use egopat3d_data::{Cache, Dataset, HandLandmarks, RecordingLandmarks};

use crate::fixture::{identity, put_1d, recording, write_both};

fn files_in(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

fn packs(root: &Path) -> Vec<PathBuf> {
    files_in(&root.join("frames"))
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "pack"))
        .collect()
}

#[test]
fn frames_round_trip_and_half_written_packs_are_never_read() {
    let dir = tempfile::tempdir().unwrap();
    let recs = [
        recording("c", "c_1", 7, |_| identity(), vec![]),
        recording("c", "c_2", 3, |_| identity(), vec![]),
    ];
    for (n, source) in write_both(dir.path(), &recs).into_iter().enumerate() {
        let root = dir.path().join(format!("cache{n}"));
        let ds = Dataset::open(&source).unwrap();
        let cache = Cache::new(&root);
        for f in 1..=7 {
            let direct = ds.frame_rgb("c", "c_1", f, 32).unwrap();
            assert_eq!(cache.frame(&ds, "c", "c_1", f, 32).unwrap(), direct);
        }
        assert_eq!(packs(&root).len(), 1, "one pack per recording and size");
        cache.frame(&ds, "c", "c_1", 2, 16).unwrap();
        cache.frame(&ds, "c", "c_2", 1, 32).unwrap();
        let all = packs(&root);
        assert_eq!(all.len(), 3);

        // A fresh cache reads the packs back; a frame not in the recording is still an error.
        let again = Cache::new(&root);
        assert_eq!(
            again.frame(&ds, "c", "c_1", 5, 32).unwrap(),
            ds.frame_rgb("c", "c_1", 5, 32).unwrap()
        );
        let err = again.frame(&ds, "c", "c_1", 8, 32).unwrap_err().to_string();
        assert!(
            err.contains("colour frame 8 is beyond the recording"),
            "{err}"
        );

        // Truncate a pack (a killed writer can't leave one, but a damaged disk can) and leave
        // garbage temp files: neither is returned as data; the pack is rebuilt.
        let pack = all
            .iter()
            .find(|p| std::fs::metadata(p).unwrap().len() > 7 * 32 * 32 * 3)
            .unwrap();
        let len = std::fs::metadata(pack).unwrap().len();
        let file = std::fs::OpenOptions::new().write(true).open(pack).unwrap();
        file.set_len(len - 100).unwrap();
        drop(file);
        std::fs::write(root.join("frames").join(".tmpKILLED"), vec![7u8; 5000]).unwrap();
        let fresh = Cache::new(&root);
        assert_eq!(
            fresh.frame(&ds, "c", "c_1", 7, 32).unwrap(),
            ds.frame_rgb("c", "c_1", 7, 32).unwrap()
        );
        assert_eq!(
            std::fs::metadata(pack).unwrap().len(),
            len,
            "rebuilt in full"
        );
        // Garbage in place of a pack: rebuilt too.
        std::fs::write(pack, b"EGP3FRM\x01 garbage").unwrap();
        let fresh = Cache::new(&root);
        assert_eq!(
            fresh.frame(&ds, "c", "c_1", 3, 32).unwrap(),
            ds.frame_rgb("c", "c_1", 3, 32).unwrap()
        );

        // The fill pass over clips' recordings writes packs a later cache reads.
        let other = dir.path().join(format!("fill{n}"));
        let clips: Vec<_> = ["c_1", "c_2", "c_1"]
            .iter()
            .map(|r| egopat3d_data::Clip {
                split: "annotest".into(),
                scene: "c".into(),
                recording: r.to_string(),
                start: 0,
                end: 2,
                target: [0.0, 0.0, 1.0],
                row: 0,
                part: egopat3d_data::ClipPart::A,
            })
            .collect();
        Cache::new(&other).fill_frames(&ds, &clips, 24).unwrap();
        assert_eq!(packs(&other).len(), 2);
    }
}

#[test]
fn an_undecodable_frame_is_cached_as_missing_and_reported() {
    let dir = tempfile::tempdir().unwrap();
    let recs = [recording("c", "c_1", 3, |_| identity(), vec![])];
    let [v1, _] = write_both(dir.path(), &recs);
    let egopat3d_data::DatasetSource::V1 { data } = &v1 else {
        unreachable!()
    };
    {
        let file = hdf5::File::open_rw(data).unwrap();
        put_1d(&file, "sequences/c/c_1/color/4", b"garbage".as_slice());
    }
    let ds = Dataset::open(&v1).unwrap();
    let cache = Cache::new(dir.path().join("cache"));
    assert_eq!(cache.frame(&ds, "c", "c_1", 3, 8).unwrap().len(), 8 * 8 * 3);
    let err = cache.frame(&ds, "c", "c_1", 4, 8).unwrap_err().to_string();
    assert!(
        err.contains("sequences/c/c_1/color/4") && err.contains(&data.display().to_string()),
        "{err}"
    );
}

fn hand(seed: f32) -> HandLandmarks {
    HandLandmarks {
        xy: std::array::from_fn(|i| [seed + i as f32 * 0.01, 0.5 - i as f32 * 0.02]),
        world: std::array::from_fn(|i| [0.001 * i as f32, seed, -0.01]),
        right: seed > 0.3,
        score: 0.9,
    }
}

#[test]
fn landmarks_round_trip_and_bad_entries_read_as_absent() {
    let dir = tempfile::tempdir().unwrap();
    let recs = [recording("c", "c_1", 2, |_| identity(), vec![])];
    for (n, source) in write_both(dir.path(), &recs).into_iter().enumerate() {
        let root = dir.path().join(format!("cache{n}"));
        let cache = Cache::new(&root);
        let params = "synthetic-gt";
        assert_eq!(cache.landmarks(&source, "c", "c_1", params).unwrap(), None);
        let lm = RecordingLandmarks {
            frames: BTreeMap::from([(1, Some(hand(0.2))), (2, None), (3, Some(hand(0.7)))]),
        };
        cache
            .put_landmarks(&source, "c", "c_1", params, &lm)
            .unwrap();
        assert_eq!(
            cache.landmarks(&source, "c", "c_1", params).unwrap(),
            Some(lm.clone())
        );
        assert_eq!(
            cache
                .landmarks(&source, "c", "c_1", "mediapipe:full:track:0.5:0.5")
                .unwrap(),
            None
        );
        assert_eq!(cache.landmarks(&source, "c", "c_2", params).unwrap(), None);

        let entries: Vec<PathBuf> = files_in(&root.join("landmarks"));
        assert_eq!(entries.len(), 1, "{entries:?}");
        let entry = &entries[0];
        let bytes = std::fs::read(entry).unwrap();
        // Truncated (as a non-atomic writer killed midway would leave it): absent, not data.
        std::fs::write(entry, &bytes[..bytes.len() / 2]).unwrap();
        assert_eq!(cache.landmarks(&source, "c", "c_1", params).unwrap(), None);
        // A complete JSON whose header disagrees with its body: absent.
        let text = String::from_utf8(bytes.clone())
            .unwrap()
            .replace("\"count\":3", "\"count\":4");
        std::fs::write(entry, text).unwrap();
        assert_eq!(cache.landmarks(&source, "c", "c_1", params).unwrap(), None);
        // Rewriting restores it.
        cache
            .put_landmarks(&source, "c", "c_1", params, &lm)
            .unwrap();
        assert_eq!(
            cache.landmarks(&source, "c", "c_1", params).unwrap(),
            Some(lm)
        );

        // A NaN landmark is refused and leaves the old entry and no temp file behind.
        let mut bad = hand(0.1);
        bad.xy[3][0] = f32::NAN;
        let nan = RecordingLandmarks {
            frames: BTreeMap::from([(1, Some(bad))]),
        };
        assert!(
            cache
                .put_landmarks(&source, "c", "c_1", params, &nan)
                .is_err()
        );
        assert_eq!(files_in(&root.join("landmarks")), entries);
    }
}
