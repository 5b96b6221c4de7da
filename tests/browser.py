"""Headless Chromium helpers for the tests (system package ``chromium``)."""

import re
import shutil
import subprocess
from pathlib import Path

PROBE = """<script>
window.addEventListener('load', () => {
  const imgs = Array.from(document.images);
  const ok = imgs.filter(i => i.complete && i.naturalWidth > 0);
  document.body.setAttribute('data-images', String(imgs.length));
  document.body.setAttribute('data-loaded', String(ok.length));
  document.body.setAttribute('data-height', String(document.body.scrollHeight));
});
</script>"""


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "headless Chromium is needed (apt-get install chromium; .ci/run installs it)"
    return exe


def _flags(profile: Path) -> list[str]:
    return ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}"]


def render(page: Path, tmp: Path) -> dict:
    """Load ``page`` (a copy with a probe script) and report image counts and height."""
    probe = page.with_name(page.stem + ".probe.html")
    text = page.read_text()
    probe.write_text(text.replace("</body>", PROBE + "</body>") if "</body>" in text
                     else text + PROBE)
    out = subprocess.run([chromium(), *_flags(tmp / "profile"), "--virtual-time-budget=10000",
                          "--dump-dom", probe.as_uri()], capture_output=True, text=True,
                         timeout=120)
    probe.unlink()
    dom = out.stdout
    get = lambda name: int(re.search(rf'data-{name}="(\d+)"', dom).group(1))  # noqa: E731
    assert "data-images" in dom, f"page did not finish loading: {out.stderr[-500:]}"
    return {"images": get("images"), "loaded": get("loaded"), "height": get("height"),
            "dom": dom}


def screenshot(page: Path, tmp: Path, png: Path) -> Path:
    subprocess.run([chromium(), *_flags(tmp / "profile-shot"), "--window-size=1200,1600",
                    f"--screenshot={png}", page.as_uri()], capture_output=True, timeout=120)
    return png
