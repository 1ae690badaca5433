//! The chronics manifest (`env::chronics_manifest`): the episode split read from a generated
//! folder's manifest is the one counting its tables gives, and a manifest that no longer describes
//! the files (a table truncated or rewritten, a row count or size edited, a table added, another
//! format) is not used for the chronics it no longer describes, so the split and the refusal of
//! bad chronics stay those of counting.

use std::io::{Read as _, Write as _};
use std::path::{Path, PathBuf};

use gridsentry::env::chronics_manifest::{FILE, Manifest};
use gridsentry::env::generator::{GeneratorOptions, Method, generate};
use gridsentry::env::split::{self, BadChronics, Episode, SkippedChronic};
use gridsentry::grid::grid2op;

mod common;

/// Episode length of the listings: 3 episodes per generated chronic of 864 steps.
const LENGTH: usize = 288;

/// Three compressed scenarios of 864 steps of the 14-bus grid, written by the generator (with
/// its manifest) into a fresh folder named like the grid.
fn generated(tag: &str, compress: bool) -> (common::TempDir, PathBuf) {
    let tmp = common::TempDir::new(tag);
    let out = tmp.path().join("rte_case14_realistic");
    let src = common::dataset("rte_case14_realistic");
    let opts = GeneratorOptions {
        count: 3,
        length: 864,
        method: Method::Window,
        compress,
        ..Default::default()
    };
    generate(&src, &out, &opts).expect("generate");
    (tmp, out)
}

type Listing = (Vec<Episode>, Vec<SkippedChronic>);

/// The listing of `dataset` in both modes, and how many chronics the manifest gave.
fn listing(dataset: &Path) -> (Result<Listing, String>, Listing, usize) {
    let ds = grid2op::load(dataset).expect("dataset");
    let fail = split::episodes(&ds.chronics, LENGTH, BadChronics::Fail)
        .map(|l| (l.episodes, l.skipped))
        .map_err(|e| e.to_string());
    let skip = split::episodes(&ds.chronics, LENGTH, BadChronics::Skip).expect("skip mode");
    let verified = skip.manifest.verified;
    (fail, (skip.episodes, skip.skipped), verified)
}

/// The listing of `dataset` counted from its tables (its manifest moved away meanwhile).
fn counted(dataset: &Path) -> (Result<Listing, String>, Listing) {
    let (manifest, aside) = (dataset.join(FILE), dataset.join("manifest.aside"));
    std::fs::rename(&manifest, &aside).expect("move the manifest aside");
    let (fail, skip, verified) = listing(dataset);
    std::fs::rename(&aside, &manifest).expect("put the manifest back");
    assert_eq!(verified, 0, "no manifest: every chronic counted");
    (fail, skip)
}

fn read_manifest(dataset: &Path) -> Manifest {
    Manifest::read(dataset)
        .expect("readable manifest")
        .expect("a manifest")
}

/// Rewrite the bzip2 table `path` keeping its header and first `rows` data rows.
fn truncate_bz2(path: &Path, rows: usize) {
    let mut text = String::new();
    bzip2::read::BzDecoder::new(std::fs::File::open(path).expect("open"))
        .read_to_string(&mut text)
        .expect("decompress");
    let kept: Vec<&str> = text.lines().take(rows + 1).collect();
    let mut enc = bzip2::write::BzEncoder::new(
        std::fs::File::create(path).expect("create"),
        bzip2::Compression::best(),
    );
    enc.write_all(format!("{}\n", kept.join("\n")).as_bytes())
        .expect("compress");
    enc.finish().expect("finish");
}

fn chronic(dataset: &Path, k: usize) -> PathBuf {
    dataset.join("chronics").join(format!("gen_{k:04}"))
}

#[test]
fn the_split_from_the_manifest_is_the_split_from_counting() {
    let (_tmp, out) = generated("manifest-same", true);
    let (fail, skip, verified) = listing(&out);
    assert_eq!(verified, 3, "every chronic's counts from the manifest");
    let (want_fail, want_skip) = counted(&out);
    let fail = fail.expect("a good folder lists");
    assert_eq!(fail, want_fail.expect("counting lists it too"));
    assert_eq!(skip, want_skip);
    assert_eq!(
        fail.0.len(),
        9,
        "3 chronics of 864 steps, episodes of {LENGTH}"
    );
    assert_eq!(
        fail.0
            .iter()
            .filter(|e| e.split == split::Split::Test)
            .count(),
        1
    );
    // The generator's manifest is the one counting the files gives.
    let ds = grid2op::load(&out).expect("dataset");
    let (counted, left_out) = split::manifest(&ds.chronics, &mut |_| {});
    assert_eq!(counted, read_manifest(&out));
    assert!(left_out.is_empty(), "{left_out:?}");
}

/// Each way a manifest can stop describing the files, on a fresh folder: the listing (both
/// modes, the refusal included) is the one counting gives, and the chronic concerned was counted.
#[test]
fn a_manifest_that_disagrees_with_the_files_is_not_trusted() {
    type Edit = fn(&Path);
    // (what, compressed tables, whether the edit changes the files' listing, the edit)
    let edits: [(&str, bool, bool, Edit); 6] = [
        // Every table of chronic 1 cut to 600 rows: 2 episodes instead of 3, the numbers after
        // it shift (the manifest, trusted, would keep 3).
        ("tables truncated", true, true, |d| {
            for f in std::fs::read_dir(chronic(d, 1)).expect("dir") {
                let f = f.expect("entry").path();
                if f.extension().is_some_and(|e| e == "bz2") {
                    truncate_bz2(&f, 600);
                }
            }
        }),
        // One table truncated: counting refuses the chronic (tables of different lengths).
        ("one table truncated", true, true, |d| {
            truncate_bz2(&chronic(d, 0).join("load_q.csv.bz2"), 500);
        }),
        // The manifest's row counts of chronic 2 edited (its size and hash left): if trusted,
        // chronic 2 would give one episode.
        ("rows edited", true, false, |d| {
            let mut m = read_manifest(d);
            for e in m.chronics.get_mut("gen_0002").expect("listed").values_mut() {
                e.rows = 300;
            }
            m.write(d).expect("write");
        }),
        // The manifest's size of a table edited.
        ("size edited", true, false, |d| {
            let mut m = read_manifest(d);
            let e = m.chronics.get_mut("gen_0000").expect("listed");
            e.get_mut("prod_p.csv.bz2").expect("listed").bytes += 1;
            m.write(d).expect("write");
        }),
        // A table the manifest does not list, shorter than the others: counting refuses it.
        ("table added", true, true, |d| {
            std::fs::write(chronic(d, 1).join("hazards.csv"), "a;b\n0;0\n0;0\n").expect("write");
        }),
        // A plain table edited in place, size kept: two rows joined into one (`\n` → `;`), so
        // counting refuses the chronic; only the hash sees it.
        ("same size, one row fewer", false, true, |d| {
            let path = chronic(d, 2).join("load_p.csv");
            let mut bytes = std::fs::read(&path).expect("read");
            let second_newline = bytes
                .iter()
                .enumerate()
                .filter(|(_, b)| **b == b'\n')
                .nth(1)
                .map(|(i, _)| i)
                .expect("rows");
            bytes[second_newline] = b';';
            std::fs::write(&path, bytes).expect("write");
        }),
    ];
    for (what, compress, files_changed, edit) in edits {
        let (_tmp, out) = generated("manifest-stale", compress);
        let (before, _, _) = listing(&out);
        let before = before.expect("the generated folder lists");
        edit(&out);
        let (fail, skip, verified) = listing(&out);
        let (want_fail, want_skip) = counted(&out);
        assert_eq!(fail, want_fail, "{what}: Fail mode as counting");
        assert_eq!(skip, want_skip, "{what}: Skip mode as counting");
        assert_eq!(verified, 2, "{what}: the edited chronic was counted");
        assert_eq!(
            fail.as_ref().ok() != Some(&before),
            files_changed,
            "{what}: whether the listing changed"
        );
    }
}

#[test]
fn a_manifest_of_another_format_is_not_used() {
    let (_tmp, out) = generated("manifest-format", true);
    let text = std::fs::read_to_string(out.join(FILE)).expect("read");
    std::fs::write(
        out.join(FILE),
        text.replace("gridsentry chronics manifest 1", "another"),
    )
    .expect("write");
    let ds = grid2op::load(&out).expect("dataset");
    let list = split::episodes(&ds.chronics, LENGTH, BadChronics::Fail).expect("lists");
    assert_eq!(list.manifest.verified, 0);
    let refused = list.manifest.refused.expect("refused");
    assert!(
        refused.contains(FILE) && refused.contains("format"),
        "{refused}"
    );
    assert_eq!(list.episodes.len(), 9);
}

/// `scenarios --write-manifest` writes the manifest counting gives, and the listing uses it.
#[test]
fn write_manifest_cli() {
    let (_tmp, out) = generated("manifest-cli", true);
    let generated = read_manifest(&out);
    std::fs::remove_file(out.join(FILE)).expect("remove");
    let shown = common::path_str(&out);
    let run = common::gridsentry(&["scenarios", "--dataset", shown, "--write-manifest"]);
    common::assert_ran(&run, "scenarios --write-manifest");
    assert_eq!(
        String::from_utf8_lossy(&run.stdout),
        format!("wrote {}: 3 of 3 chronics\n", out.join(FILE).display())
    );
    assert_eq!(read_manifest(&out), generated);
    let (_, _, verified) = listing(&out);
    assert_eq!(verified, 3);
}
