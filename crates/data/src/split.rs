//! Train / test splits of a data set: image-wise and object-wise k-fold, a simple ratio
//! split, and their list files.
//!
//! # Protocols
//! - **Image-wise** ([`Split::image_wise`]): the images, sorted by id and shuffled with
//!   `ChaCha8Rng::seed_from_u64(seed)`, are dealt round-robin into k folds (sizes differ by
//!   at most one).
//! - **Object-wise** ([`Split::object_wise`]): every image of one physical object
//!   ([`crate::Sample::object_key`]) goes into the same fold. Objects, sorted by key and
//!   shuffled with the seed, are assigned one by one to the fold holding the fewest images
//!   so far (ties: the lowest fold), which keeps fold sizes close.
//! - **Ratio** ([`Split::ratio`]): the GG-CNN / GR-ConvNet protocol, one split with the
//!   first `train_fraction` of the ids (floor, in id order, or shuffled with a seed) for
//!   training: two folds, fold 0 the training part and **fold 1 the test part**, so
//!   `test_ids(1)` is the held-out 10% of a 90/10 split.
//! - **VMRD image sets** ([`Split::from_image_sets`]): fold 0 `trainval`, fold 1 `test`.
//!
//! The same ids and seed give the same folds on every platform; the fold order of ids is
//! the shuffled order.
//!
//! # File format ([`Split::write`], [`Split::read`])
//! One file, tab-separated (`<TAB>` below is one tab character), `#` comment lines and
//! blank lines ignored, a header line `fold<TAB>id`, then one line per id:
//! ```text
//! # mtgrasp split: image-wise, 5 folds, seed 42
//! fold<TAB>id
//! 0<TAB>pcd0107
//! 0<TAB>pcd0153
//! 1<TAB>pcd0100
//! ```
//! Folds are numbered from 0; the number of folds is the largest fold number plus one, and
//! every fold up to it must have an id. An id listed twice is an error.

use crate::text::{content_lines, fields, read_text};
use crate::{DataError, Sample};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use thiserror::Error;

/// Why a split could not be made or used.
#[derive(Debug, Error)]
pub enum SplitError {
    /// k must be at least 2.
    #[error("a k-fold split needs at least 2 folds, got {0}")]
    TooFewFolds(usize),
    /// More folds than images (or objects, object-wise).
    #[error("cannot make {folds} folds from {items} {what}")]
    TooFewItems {
        /// Folds asked for.
        folds: usize,
        /// Items available.
        items: usize,
        /// `"images"` or `"objects"`.
        what: &'static str,
    },
    /// Object-wise split over a sample without an object id.
    #[error("sample {0} has no object id (z.txt / objects.tsv): object-wise split impossible")]
    MissingObjectKey(String),
    /// The same id twice in the input.
    #[error("id {0} appears twice")]
    DuplicateId(String),
    /// A fraction outside (0, 1).
    #[error("train fraction must be in (0, 1), got {0}")]
    BadFraction(f64),
    /// A fold number past the last fold.
    #[error("fold {fold} does not exist: the split has {folds} folds (0..{folds})")]
    NoSuchFold {
        /// Fold asked for.
        fold: usize,
        /// Folds in the split.
        folds: usize,
    },
    /// A file problem (with file and line).
    #[error(transparent)]
    File(#[from] DataError),
}

/// A partition of sample ids into folds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Split {
    /// The folds, each a list of sample ids; every id is in exactly one fold.
    pub folds: Vec<Vec<String>>,
}

fn shuffle<T>(items: &mut [T], seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Fisher-Yates, written out so that the order only depends on ChaCha8's stream.
    for i in (1..items.len()).rev() {
        let j = rng.random_range(0..=i);
        items.swap(i, j);
    }
}

fn sorted_unique(ids: &[String]) -> Result<Vec<String>, SplitError> {
    let mut v = ids.to_vec();
    v.sort();
    if let Some(w) = v.windows(2).find(|w| w[0] == w[1]) {
        return Err(SplitError::DuplicateId(w[0].clone()));
    }
    Ok(v)
}

impl Split {
    /// Image-wise k-fold split of `ids` (see the module doc).
    pub fn image_wise(ids: &[String], k: usize, seed: u64) -> Result<Self, SplitError> {
        if k < 2 {
            return Err(SplitError::TooFewFolds(k));
        }
        let mut v = sorted_unique(ids)?;
        if v.len() < k {
            return Err(SplitError::TooFewItems {
                folds: k,
                items: v.len(),
                what: "images",
            });
        }
        shuffle(&mut v, seed);
        let mut folds = vec![Vec::new(); k];
        for (i, id) in v.into_iter().enumerate() {
            folds[i % k].push(id);
        }
        Ok(Self { folds })
    }

    /// Object-wise k-fold split of `samples`: all images of one object in one fold (see the
    /// module doc). Every sample needs an object key.
    pub fn object_wise(samples: &[Sample], k: usize, seed: u64) -> Result<Self, SplitError> {
        if k < 2 {
            return Err(SplitError::TooFewFolds(k));
        }
        let mut groups: BTreeMap<&str, Vec<String>> = BTreeMap::new();
        let mut seen = std::collections::BTreeSet::new();
        for s in samples {
            let key = s
                .object_key
                .as_deref()
                .ok_or_else(|| SplitError::MissingObjectKey(s.id.clone()))?;
            if !seen.insert(s.id.as_str()) {
                return Err(SplitError::DuplicateId(s.id.clone()));
            }
            groups.entry(key).or_default().push(s.id.clone());
        }
        if groups.len() < k {
            return Err(SplitError::TooFewItems {
                folds: k,
                items: groups.len(),
                what: "objects",
            });
        }
        let mut groups: Vec<Vec<String>> = groups
            .into_values()
            .map(|mut g| {
                g.sort();
                g
            })
            .collect();
        shuffle(&mut groups, seed);
        let mut folds: Vec<Vec<String>> = vec![Vec::new(); k];
        for g in groups {
            let target = (0..k).min_by_key(|&f| (folds[f].len(), f)).unwrap_or(0);
            folds[target].extend(g);
        }
        Ok(Self { folds })
    }

    /// Ratio split (GG-CNN protocol): fold 0 = the first `floor(train_fraction * n)` ids,
    /// fold 1 = the rest (the test part). Ids are taken in sorted order, or shuffled with
    /// `shuffle_seed`. Both parts must be non-empty.
    pub fn ratio(
        ids: &[String],
        train_fraction: f64,
        shuffle_seed: Option<u64>,
    ) -> Result<Self, SplitError> {
        if !(train_fraction > 0.0 && train_fraction < 1.0) {
            return Err(SplitError::BadFraction(train_fraction));
        }
        let mut v = sorted_unique(ids)?;
        if let Some(seed) = shuffle_seed {
            shuffle(&mut v, seed);
        }
        let cut = (train_fraction * v.len() as f64).floor() as usize;
        if cut == 0 || cut == v.len() {
            return Err(SplitError::TooFewItems {
                folds: 2,
                items: v.len(),
                what: "images",
            });
        }
        let test = v.split_off(cut);
        Ok(Self {
            folds: vec![v, test],
        })
    }

    /// The VMRD protocol: fold 0 `trainval`, fold 1 `test` (read with
    /// [`crate::vmrd::read_image_set`]). An id in both is an error.
    pub fn from_image_sets(trainval: Vec<String>, test: Vec<String>) -> Result<Self, SplitError> {
        let all: Vec<String> = trainval.iter().chain(&test).cloned().collect();
        sorted_unique(&all)?;
        Ok(Self {
            folds: vec![trainval, test],
        })
    }

    /// Number of folds.
    pub fn k(&self) -> usize {
        self.folds.len()
    }

    /// The test ids of fold `fold`: the fold itself.
    pub fn test_ids(&self, fold: usize) -> Result<&[String], SplitError> {
        self.folds
            .get(fold)
            .map(Vec::as_slice)
            .ok_or(SplitError::NoSuchFold {
                fold,
                folds: self.folds.len(),
            })
    }

    /// The training ids of fold `fold`: every other fold, in fold order.
    pub fn train_ids(&self, fold: usize) -> Result<Vec<String>, SplitError> {
        self.test_ids(fold)?;
        Ok(self
            .folds
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != fold)
            .flat_map(|(_, f)| f.iter().cloned())
            .collect())
    }

    /// The fold holding `id`.
    pub fn fold_of(&self, id: &str) -> Option<usize> {
        self.folds.iter().position(|f| f.iter().any(|i| i == id))
    }

    /// The file text (see the module doc); `comment` becomes a `#` line when not empty.
    pub fn to_text(&self, comment: &str) -> String {
        let mut s = String::new();
        for c in comment.lines() {
            let _ = writeln!(s, "# {c}");
        }
        s.push_str("fold\tid\n");
        for (k, f) in self.folds.iter().enumerate() {
            for id in f {
                let _ = writeln!(s, "{k}\t{id}");
            }
        }
        s
    }

    /// Writes the split file atomically (see the module doc).
    pub fn write(&self, path: &Path, comment: &str) -> Result<(), DataError> {
        for id in self.folds.iter().flatten() {
            if id.is_empty() || id.contains(char::is_whitespace) {
                return Err(DataError::file(path, format!("bad id {id:?}")));
            }
        }
        crate::atomic::write_atomic_bytes(path, self.to_text(comment).as_bytes())
    }

    /// Parses split file text; `path` names the file in errors (with the line).
    pub fn parse(text: &str, path: &Path) -> Result<Self, DataError> {
        let mut lines = content_lines(text).filter(|(_, l)| !l.starts_with('#'));
        match lines.next() {
            Some((_, h)) if h.split_whitespace().collect::<Vec<_>>() == ["fold", "id"] => {}
            Some((line, _)) => {
                return Err(DataError::at_line(
                    path,
                    line,
                    "expected the header `fold<TAB>id`",
                ));
            }
            None => return Err(DataError::file(path, "empty split file")),
        }
        let mut folds: Vec<Vec<String>> = Vec::new();
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for (line, content) in lines {
            let cols = fields(content, 2..=2, path, line, |_| {
                "expected `fold<TAB>id`".into()
            })?;
            let k: usize = cols[0].parse().map_err(|_| {
                DataError::at_line(path, line, format!("bad fold number {:?}", cols[0]))
            })?;
            if k > 10_000 {
                return Err(DataError::at_line(
                    path,
                    line,
                    format!("fold number {k} is implausibly large"),
                ));
            }
            if let Some(first) = seen.insert(cols[1].to_string(), line) {
                return Err(DataError::at_line(
                    path,
                    line,
                    format!("id {} already listed at line {first}", cols[1]),
                ));
            }
            if folds.len() <= k {
                folds.resize(k + 1, Vec::new());
            }
            folds[k].push(cols[1].to_string());
        }
        if folds.is_empty() {
            return Err(DataError::file(path, "split file lists no id"));
        }
        if let Some(empty) = folds.iter().position(Vec::is_empty) {
            return Err(DataError::file(path, format!("fold {empty} has no id")));
        }
        Ok(Self { folds })
    }

    /// Reads a split file (see the module doc).
    pub fn read(path: &Path) -> Result<Self, DataError> {
        Self::parse(&read_text(path)?, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::path::PathBuf;

    fn ids(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("pcd{:04}", 100 + i)).collect()
    }

    fn sample(id: &str, key: Option<&str>) -> Sample {
        Sample {
            id: id.into(),
            image_path: PathBuf::new(),
            depth_path: None,
            size: None,
            objects: vec![],
            grasps: vec![],
            object_key: key.map(Into::into),
        }
    }

    #[test]
    fn image_wise_is_a_balanced_deterministic_partition() {
        let v = ids(23);
        let a = Split::image_wise(&v, 5, 7).unwrap();
        let b = Split::image_wise(&v.iter().rev().cloned().collect::<Vec<_>>(), 5, 7).unwrap();
        assert_eq!(a, b, "input order must not matter");
        let c = Split::image_wise(&v, 5, 8).unwrap();
        assert_ne!(a, c, "another seed gives other folds");
        let sizes: Vec<usize> = a.folds.iter().map(Vec::len).collect();
        assert_eq!(sizes, vec![5, 5, 5, 4, 4]);
        let mut all: Vec<String> = a.folds.concat();
        all.sort();
        assert_eq!(all, v);
        for k in 0..5 {
            let train = a.train_ids(k).unwrap();
            let test = a.test_ids(k).unwrap();
            assert_eq!(train.len() + test.len(), 23);
            assert!(test.iter().all(|t| !train.contains(t)));
        }
        assert!(matches!(a.test_ids(5), Err(SplitError::NoSuchFold { .. })));
        assert!(Split::image_wise(&v, 1, 0).is_err());
        assert!(Split::image_wise(&ids(3), 5, 0).is_err());
        let mut dup = ids(6);
        dup.push("pcd0100".into());
        assert!(matches!(
            Split::image_wise(&dup, 2, 0),
            Err(SplitError::DuplicateId(_))
        ));
    }

    #[test]
    fn object_wise_keeps_objects_together() {
        let mut samples = Vec::new();
        for i in 0..40 {
            let key = format!("{}", i / 3);
            samples.push(sample(&format!("pcd{:04}", i), Some(&key)));
        }
        let s = Split::object_wise(&samples, 5, 1).unwrap();
        for obj in 0..14 {
            let folds: std::collections::BTreeSet<usize> = samples
                .iter()
                .filter(|x| x.object_key.as_deref() == Some(&obj.to_string()))
                .map(|x| s.fold_of(&x.id).unwrap())
                .collect();
            assert_eq!(folds.len(), 1, "object {obj} split over folds {folds:?}");
        }
        let sizes: Vec<usize> = s.folds.iter().map(Vec::len).collect();
        assert!(
            sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 3,
            "{sizes:?}"
        );
        assert_eq!(s, Split::object_wise(&samples, 5, 1).unwrap());
        samples.push(sample("pcd9999", None));
        assert!(matches!(
            Split::object_wise(&samples, 5, 1),
            Err(SplitError::MissingObjectKey(id)) if id == "pcd9999"
        ));
        assert!(Split::object_wise(&samples[..6], 5, 1).is_err());
    }

    #[test]
    fn ratio_split_holds_out_the_tail() {
        let s = Split::ratio(&ids(81), 0.9, None).unwrap();
        assert_eq!(s.folds[0].len(), 72);
        assert_eq!(s.test_ids(1).unwrap().len(), 9);
        assert_eq!(s.folds[1][0], "pcd0172");
        let r = Split::ratio(&ids(81), 0.9, Some(3)).unwrap();
        assert_eq!(r.folds[1].len(), 9);
        assert_ne!(r, s);
        assert!(Split::ratio(&ids(5), 1.0, None).is_err());
        assert!(Split::ratio(&ids(5), f64::NAN, None).is_err());
        assert!(Split::ratio(&ids(1), 0.5, None).is_err());
    }

    #[test]
    fn file_round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("split.tsv");
        let s = Split::image_wise(&ids(12), 3, 42).unwrap();
        s.write(&p, "image-wise, 3 folds, seed 42").unwrap();
        assert_eq!(Split::read(&p).unwrap(), s);
        let f = Path::new("s.tsv");
        assert_eq!(Split::parse("0\ta\n", f).unwrap_err().line, Some(1));
        assert_eq!(
            Split::parse("fold\tid\n0\ta\nx\tb\n", f).unwrap_err().line,
            Some(3)
        );
        assert_eq!(
            Split::parse("fold\tid\n0\ta\n1\ta\n", f).unwrap_err().line,
            Some(3)
        );
        assert!(
            Split::parse("fold\tid\n0\ta\n2\tb\n", f)
                .unwrap_err()
                .message
                .contains("fold 1")
        );
        assert!(Split::parse("# c\n", f).is_err());
        let ok = Split::parse("# c\n\nfold\tid\r\n1\tb\r\n0\ta\r\n", f).unwrap();
        assert_eq!(ok.folds, vec![vec!["a".to_string()], vec!["b".to_string()]]);
        let vm = Split::from_image_sets(vec!["1".into()], vec!["2".into()]).unwrap();
        assert_eq!(vm.test_ids(1).unwrap(), ["2".to_string()]);
        assert!(Split::from_image_sets(vec!["1".into()], vec!["1".into()]).is_err());
    }

    proptest! {
        #[test]
        fn parse_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = Split::parse(&String::from_utf8_lossy(&bytes), Path::new("fuzz"));
        }

        #[test]
        fn every_id_in_exactly_one_fold(n in 2usize..60, k in 2usize..7, seed in any::<u64>()) {
            prop_assume!(n >= k);
            let s = Split::image_wise(&ids(n), k, seed).unwrap();
            let mut all = s.folds.concat();
            all.sort();
            prop_assert_eq!(all, ids(n));
            prop_assert_eq!(Split::parse(&s.to_text(""), Path::new("x")).unwrap(), s);
        }
    }
}
