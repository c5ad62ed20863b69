#!/usr/bin/env python3
"""Screenshots of what a participant sees, for docs/scenes/.

Takes a debug participant (a direct link) through the journey of a running
server up to a training page and a test page, and photographs each at a
phone's size (390x844) and a laptop's (1280x800) in headless Chromium, with
the animation run to its end (virtual time) so that the outlines and the
paths are drawn. Also the instructions page (its figure).

    exemplar serve --db /tmp/shots.db --bind 127.0.0.1:3111 &
    scripts/screenshots.py --url http://127.0.0.1:3111 --out docs/scenes

Needs Debian's chromium. Uses nothing but the standard library."""
import argparse, html.parser, os, subprocess, sys, urllib.parse, urllib.request


class Form(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.action, self.fields, self.h1, self._in_h1 = None, {}, "", False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "form" and a.get("method") == "post" and self.action is None:
            self.action = a.get("action")
        if tag == "input" and a.get("type") == "hidden":
            self.fields[a["name"]] = a.get("value", "")
        if tag == "h1":
            self._in_h1 = True

    def handle_endtag(self, tag):
        if tag == "h1":
            self._in_h1 = False

    def handle_data(self, data):
        if self._in_h1:
            self.h1 += data


class NoRedirect(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, *args, **kwargs):
        return None


opener = urllib.request.build_opener(NoRedirect)


def request(url, data=None):
    body = urllib.parse.urlencode(data).encode() if data is not None else None
    try:
        r = opener.open(urllib.request.Request(url, data=body))
        return r.status, r.headers, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.headers, e.read().decode()


def page(base, path):
    status, _, text = request(base + path)
    assert status == 200, (path, status, text[:300])
    f = Form()
    f.feed(text)
    return f


def answer(base, form, extra):
    status, headers, text = request(base + form.action, {**form.fields, **extra})
    assert status == 303, (form.action, status, text[:300])


def shoot(url, out, width, height):
    subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--disable-background-networking", "--disable-component-update", "--no-first-run",
         f"--window-size={width},{height}", "--virtual-time-budget=8000",
         f"--screenshot={out}", url],
        check=True, capture_output=True)
    print("wrote", out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", default="http://127.0.0.1:3111")
    ap.add_argument("--out", default="docs/scenes")
    args = ap.parse_args()
    base = args.url.rstrip("/")
    os.makedirs(args.out, exist_ok=True)
    status, headers, _ = request(base + "/?direct=1")
    assert status == 303, status
    path = headers["Location"]
    sizes = [("phone", 390, 844), ("laptop", 1280, 800)]
    answer(base, page(base, path), {"agree": "yes"})
    instructions = page(base, path)
    assert instructions.h1 == "Instructions", instructions.h1
    for name, w, h in sizes:
        shoot(base + path, f"{args.out}/instructions-{name}.png", w, h * 2)
    answer(base, instructions, {})
    first = page(base, path)
    assert first.h1.startswith("Example"), first.h1
    for name, w, h in sizes:
        shoot(base + path, f"{args.out}/training-{name}.png", w, h)
    while True:
        f = page(base, path)
        if f.h1.startswith("Question"):
            break
        answer(base, f, {})
    for name, w, h in sizes:
        shoot(base + path, f"{args.out}/test-{name}.png", w, h)
    # The whole test page on a phone: the four options one a row.
    shoot(base + path, f"{args.out}/test-phone-whole.png", 390, 1900)


if __name__ == "__main__":
    sys.exit(main())
