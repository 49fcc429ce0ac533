#!/usr/bin/env python3
"""The operator page in a real browser: headless Chromium driven through WebDriver against a
simulated cell (cell-controller in lockstep: the cell's clock moves with its waits, however busy
the machine) and cell-hmi, both on LCM multicast. Run inside the
private network namespace that tools/test.sh makes (ctest label netns): nothing leaves loopback.

Checks: the page shows the cell's state changes in the order the daemon made them; pause moves
the cell to Paused and resume continues it; stop ends the run; the page's counters equal the
run's summary; a request from an address other than 127.0.0.1 is refused without the
credential (and a control request without the page's CSRF token is refused too). Saves
screenshots and the measured figures (latency from the HMI's receipt to the page's DOM, the
pause's delay, cell-hmi's CPU and memory) to --out; timings are reported, not asserted.
"""
import argparse
import base64
import hashlib
import http.client
import json
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time

from selenium import webdriver
from selenium.webdriver.chrome.options import Options
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By

LCM_URL = "udpm://239.255.76.68:7671?ttl=0"
TOKEN = "operator-test-token-7f3a"


class Failure(Exception):
    pass


def check(cond, what):
    if not cond:
        raise Failure(what)


def wait_for(pred, timeout_s, what, every_s=0.05):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        v = pred()
        if v:
            return v
        time.sleep(every_s)
    raise Failure("timed out after %.0f s waiting for %s" % (timeout_s, what))


def request(port, method, path, source="127.0.0.1", headers=None, body=None):
    """One HTTP request from `source` (an address of this namespace's loopback)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10, source_address=(source, 0))
    conn.request(method, path, body=body, headers=headers or {})
    r = conn.getresponse()
    data = r.read()
    conn.close()
    return r.status, data


def cpu_s(pid):
    with open("/proc/%d/stat" % pid) as f:
        parts = f.read().rsplit(")", 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")


def peak_rss_mb(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return 0.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--objects", type=int, default=12)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix="hmi-test-")
    sock = os.path.join(tmp, "control.sock")
    cfg = os.path.join(a.source, "config", "sim.yaml")
    sets = ["--set", "controller.control_socket=" + sock, "--set", "controller.journal=" + os.path.join(tmp, "journal.jsonl"),
            "--set", "sim.lockstep=true"]
    procs = []
    driver = None
    figures = {}
    try:
        port_file = os.path.join(tmp, "port")
        hmi_log = open(os.path.join(a.out, "cell-hmi.log"), "w")
        hmi = subprocess.Popen([os.path.join(a.bin, "cell-hmi"), "--config", cfg, "--lcm-url", LCM_URL, "--listen", "127.0.0.1:0",
                                "--port-file", port_file, "--set", "hmi.token_sha256=" + hashlib.sha256(TOKEN.encode()).hexdigest()] + sets,
                               stderr=hmi_log)
        procs.append(hmi)
        wait_for(lambda: os.path.exists(port_file) and open(port_file).read().strip(), 10, "cell-hmi to listen")
        port = int(open(port_file).read())

        # Access: loopback is the panel itself; 127.0.0.2 stands for any other address.
        st, body = request(port, "GET", "/api/session")
        check(st == 200, "the session from 127.0.0.1: %d" % st)
        csrf = json.loads(body)["csrf"]
        ctl = json.dumps({"cell": 0, "command": "pause"})
        jh = {"Content-Type": "application/json"}
        st, _ = request(port, "GET", "/api/session", source="127.0.0.2")
        check(st == 401, "a page request from 127.0.0.2 without the credential must be refused (got %d)" % st)
        st, _ = request(port, "POST", "/api/control", source="127.0.0.2", headers=dict(jh, **{"X-CSRF-Token": csrf}), body=ctl)
        check(st == 401, "a control request from 127.0.0.2 without the credential must be refused (got %d)" % st)
        st, _ = request(port, "POST", "/api/control", source="127.0.0.2",
                        headers=dict(jh, **{"X-CSRF-Token": csrf, "Authorization": "Bearer wrong-token-000"}), body=ctl)
        check(st == 401, "a wrong token must be refused (got %d)" % st)
        basic = "Basic " + base64.b64encode(("operator:" + TOKEN).encode()).decode()
        st, _ = request(port, "POST", "/api/control", source="127.0.0.2", headers=dict(jh, Authorization=basic), body=ctl)
        check(st == 403, "a control request with the credential but without the CSRF token must be refused (got %d)" % st)
        st, _ = request(port, "GET", "/api/session", source="127.0.0.2", headers={"Authorization": basic})
        check(st == 200, "the credential must let 127.0.0.2 in (got %d)" % st)
        st, _ = request(port, "POST", "/api/control", headers=jh, body=ctl)
        check(st == 403, "a control request without the CSRF token must be refused even from loopback (got %d)" % st)
        st, _ = request(port, "GET", "/api/control")
        check(st == 405, "control is POST only (got %d)" % st)
        st, _ = request(port, "POST", "/api/control", headers=dict(jh, **{"X-CSRF-Token": csrf}), body=json.dumps({"cell": 0, "command": "jump"}))
        check(st == 400, "an unknown command must be refused (got %d)" % st)

        opts = Options()
        for o in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,1250",
                  "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync"]:
            opts.add_argument(o)
        opts.binary_location = "/usr/bin/chromium"
        driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
        driver.set_page_load_timeout(20)
        driver.get("http://127.0.0.1:%d/" % port)
        wait_for(lambda: driver.execute_script("return window.hmi && window.hmi.cells.length === 1"), 10, "the page to build its cell")
        for e in driver.find_elements(By.CSS_SELECTOR, "script[src], link[href], img[src]"):
            src = e.get_attribute("src") or e.get_attribute("href") or ""
            check(src.startswith("http://127.0.0.1:%d/" % port), "the page loads something from elsewhere: " + src)

        cpu0, t_run0 = cpu_s(hmi.pid), time.monotonic()
        ctl_log_path = os.path.join(a.out, "cell-controller.log")
        summary_path = os.path.join(tmp, "summary.json")
        ctl_log = open(ctl_log_path, "w")
        controller = subprocess.Popen([os.path.join(a.bin, "cell-controller"), "--config", cfg, "--lcm-url", LCM_URL, "--summary", summary_path,
                                       "--set", "sim.objects=%d" % a.objects] + sets, stdout=ctl_log, stderr=subprocess.STDOUT)
        procs.append(controller)

        def dom(cls):
            return driver.find_element(By.CSS_SELECTOR, "section.cell ." + cls).text

        def picked():
            m = re.match(r"(\d+)", dom("picked"))
            return int(m.group(1)) if m else -1

        wait_for(lambda: picked() >= 2, 120, "two picks on the page")
        driver.save_screenshot(os.path.join(a.out, "hmi-running.png"))
        driver.find_element(By.CSS_SELECTOR, "section.cell button[data-command=pause]").click()
        t_click = time.monotonic()
        wait_for(lambda: dom("state") == "Paused", 30, "the page to show Paused")
        figures["pause_to_paused_on_page_s"] = time.monotonic() - t_click
        held = picked()
        time.sleep(2.0)
        check(dom("state") == "Paused" and picked() == held, "the cell must stay paused (state %s, picked %d then %d)" % (dom("state"), held, picked()))
        driver.save_screenshot(os.path.join(a.out, "hmi-paused.png"))
        driver.find_element(By.CSS_SELECTOR, "section.cell button[data-command=resume]").click()
        wait_for(lambda: dom("state") != "Paused", 10, "the page to leave Paused")
        wait_for(lambda: picked() > held, 120, "a pick after resuming")
        stop_at = min(a.objects - 1, held + 2)
        wait_for(lambda: picked() >= stop_at, 120, "%d picks" % stop_at)
        driver.find_element(By.CSS_SELECTOR, "section.cell button[data-command=stop]").click()
        controller.wait(timeout=60)
        procs.remove(controller)
        t_run = time.monotonic() - t_run0
        figures["hmi_cpu_percent_of_one_core"] = 100.0 * (cpu_s(hmi.pid) - cpu0) / t_run
        summary = json.load(open(summary_path))
        # The stop ends the run between steps ("stopped by request") or in a motion ("stopped during motion").
        check(summary["final_state"] == "Fault" and summary["fault"] in ("stopped by request", "stopped during motion"),
              "the run must end by the stop: %s" % summary.get("fault"))
        wait_for(lambda: dom("state") == "Fault", 10, "the page to show the stop")
        time.sleep(1.0)  # the last telemetry (the daemon's final state and picks)
        driver.save_screenshot(os.path.join(a.out, "hmi-stopped.png"))

        # The counters against the summary.
        check(picked() == summary["picked"], "picked on the page %d, in the summary %d" % (picked(), summary["picked"]))
        fa = re.match(r"(\d+) of (\d+)", dom("first-attempt"))
        check(fa is not None, "first-attempt success on the page: '%s'" % dom("first-attempt"))
        check(int(fa.group(1)) == summary["first_attempt_success"], "first-attempt success: page %s, summary %d" % (fa.group(1), summary["first_attempt_success"]))
        check(int(dom("failed")) == summary["failed_picks"], "failed picks: page %s, summary %d" % (dom("failed"), summary["failed_picks"]))
        check(dom("picked").endswith("/ %d" % a.objects), "the bin's total on the page: '%s'" % dom("picked"))

        # The state changes, in order, against the daemon's log.
        ctl_log.close()
        made = re.findall(r"cell: \w+ -> (\w+)", open(ctl_log_path).read())
        shown = [li.get_attribute("data-state") for li in driver.find_elements(By.CSS_SELECTOR, "section.cell ol.transitions li")]
        check(shown == made, "state changes: the page shows %s, the daemon made %s" % (shown, made))
        check("Paused" in shown, "the pause must be among the state changes")

        lat = driver.execute_script("return window.hmi.latencies")
        lat_sorted = sorted(lat)
        figures.update({
            "messages_to_dom": len(lat),
            "latency_ms_median": statistics.median(lat) if lat else None,
            "latency_ms_p99": lat_sorted[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else None,
            "latency_ms_max": lat_sorted[-1] if lat else None,
            "hmi_peak_rss_mb": peak_rss_mb(hmi.pid),
            "run_s": t_run,
            "picked": summary["picked"],
            "state_changes": len(shown),
        })
        check(len(lat) > 10, "the page must have applied telemetry updates (%d)" % len(lat))
        with open(os.path.join(a.out, "hmi-browser.json"), "w") as f:
            json.dump(figures, f, indent=1)
        print(json.dumps(figures, indent=1))
        print("hmi browser test: ok")
        return 0
    except Failure as e:
        print("hmi browser test FAILED: %s" % e, file=sys.stderr)
        if driver:
            driver.save_screenshot(os.path.join(a.out, "hmi-failure.png"))
        return 1
    finally:
        if driver:
            driver.quit()
        for p in procs:
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


if __name__ == "__main__":
    sys.exit(main())
