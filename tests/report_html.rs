//! `report.html` in a real browser: a comparison is written, the page opened in headless
//! Chromium (Debian's `chromium`), screenshotted, and the screenshots checked to show the page
//! (text drawn on the first screen) and its inline figures (the charts' coloured series).
//!
//! Without a browser the test says it skipped and passes, unless `SILOFLOW_REQUIRE_BROWSER`
//! is set; `tools/report/check-html.sh` installs Chromium and runs it with that set. The
//! browser can be named with `SILOFLOW_CHROMIUM`.

use resvg::tiny_skia::Pixmap;
use siloflow::Scene;
use siloflow::compare;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The browser to use: `SILOFLOW_CHROMIUM`, else `chromium` or `chromium-browser` on the path.
fn browser() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SILOFLOW_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).find_map(|dir| {
        ["chromium", "chromium-browser"]
            .iter()
            .map(|n| dir.join(n))
            .find(|p| p.is_file())
    })
}

/// Screenshots `page` at `width` x `height` pixels into `png`; panics if the browser fails or
/// hangs for two minutes.
fn screenshot(
    browser: &Path,
    page: &Path,
    png: &Path,
    (width, height): (u32, u32),
    profile: &Path,
) {
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            "--disable-extensions",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--window-size={width},{height}"))
        .arg(format!("--screenshot={}", png.display()))
        .arg(format!("file://{}", page.display()))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("browser starts");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "{} failed: {status}", browser.display());
            break;
        }
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("{} did not finish in 120 s", browser.display());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(png.is_file(), "no screenshot at {}", png.display());
}

/// Pixels of `image` (RGBA, demultiplied) that `pick` selects.
fn count(image: &Pixmap, pick: impl Fn(u8, u8, u8) -> bool) -> usize {
    image
        .pixels()
        .iter()
        .map(|p| p.demultiply())
        .filter(|p| pick(p.red(), p.green(), p.blue()))
        .count()
}

#[test]
fn report_html_renders_its_text_and_figures_in_headless_chromium() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("tests/scenes/good/void-ckm-2d.toml")).unwrap();
    let c = compare::compare(&scene, scene.seed, 1, false).unwrap();
    let base = std::env::temp_dir().join(format!("siloflow-html-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let dir = compare::write(&scene, scene.seed, &c, &base).unwrap();
    let page = dir.join("report.html");
    let html = std::fs::read_to_string(&page).unwrap();

    // Self-contained: the figures inline, nothing to fetch.
    assert_eq!(
        html.matches("<svg").count(),
        c.charts.len(),
        "every chart inline once"
    );
    let fetched = html
        .replace("http://www.w3.org/2000/svg", "")
        .to_lowercase();
    for sign in [
        "http:", "https:", "<img", "<link", "<script", "@import", "url(",
    ] {
        assert!(!fetched.contains(sign), "report.html fetches: {sign}");
    }

    let Some(browser) = browser() else {
        assert!(
            std::env::var_os("SILOFLOW_REQUIRE_BROWSER").is_none(),
            "no Chromium found, and SILOFLOW_REQUIRE_BROWSER is set"
        );
        eprintln!(
            "SKIPPED the browser check of report.html: no Chromium on the path (install it with tools/report/check-html.sh, or name it in SILOFLOW_CHROMIUM); the page's self-containment was checked"
        );
        let _ = std::fs::remove_dir_all(&base);
        return;
    };
    let profile = base.join("browser-profile");
    let first = base.join("first-screen.png");
    let whole = base.join("whole-page.png");
    screenshot(&browser, &page, &first, (1280, 900), &profile);
    screenshot(&browser, &page, &whole, (1280, 9000), &profile);

    let first_image = Pixmap::decode_png(&std::fs::read(&first).unwrap()).expect("PNG decodes");
    assert_eq!((first_image.width(), first_image.height()), (1280, 900));
    // The first screen is the title and the answer: dark lettering on white.
    let dark = count(&first_image, |r, g, b| r < 90 && g < 90 && b < 90);
    let white = count(&first_image, |r, g, b| r > 240 && g > 240 && b > 240);
    eprintln!("first screen: {dark} dark pixels, {white} white");
    assert!(dark > 2000, "first screen has no text ({dark} dark pixels)");
    assert!(white > 200_000, "first screen is not a white page");

    // Down the page the figures: the charts' second series is red (#d62728), which nothing
    // else on the page is, so red pixels mean the inline SVGs were drawn.
    let whole_image = Pixmap::decode_png(&std::fs::read(&whole).unwrap()).expect("PNG decodes");
    let red = count(&whole_image, |r, g, b| r > 170 && g < 90 && b < 90);
    let blue = count(&whole_image, |r, g, b| b > 140 && r < 80 && g < 160);
    eprintln!("whole page: {red} red and {blue} blue pixels of chart series");
    assert!(red > 300, "no figure rendered ({red} red pixels)");
    if let Some(keep) = std::env::var_os("SILOFLOW_KEEP_SCREENSHOTS") {
        let keep = PathBuf::from(keep);
        std::fs::create_dir_all(&keep).unwrap();
        std::fs::copy(&first, keep.join("first-screen.png")).unwrap();
        std::fs::copy(&whole, keep.join("whole-page.png")).unwrap();
    }
    let _ = std::fs::remove_dir_all(&base);
}
