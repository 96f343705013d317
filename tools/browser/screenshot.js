// Screenshot of a web page in headless Chromium (Debian's /usr/bin/chromium, WebGL through SwiftShader).
//   node screenshot.js URL OUT.png [--wait-ms N] [--width W] [--height H]
// Exit 0 when the screenshot is written, 1 otherwise.
const { chromium } = require('playwright-core');

async function main() {
  const args = process.argv.slice(2);
  const option = (name, fallback) => {
    const i = args.indexOf(name);
    return i >= 0 ? Number(args[i + 1]) : fallback;
  };
  const [url, out] = args;
  if (!url || !out) {
    console.error('usage: node screenshot.js URL OUT.png [--wait-ms N] [--width W] [--height H]');
    process.exit(2);
  }
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    headless: true,
    args: [
      '--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
      // The machine has no network beyond loopback: keep Chromium from trying.
      '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run',
      '--disable-quic',
    ],
  });
  try {
    const page = await browser.newPage({ viewport: { width: option('--width', 1600), height: option('--height', 900) } });
    page.on('console', (message) => { if (message.type() === 'error') console.error('page:', message.text()); });
    await page.goto(url, { waitUntil: 'load', timeout: 60000 });
    await page.waitForSelector('canvas', { timeout: 60000 });
    await page.waitForTimeout(option('--wait-ms', 15000));
    // Software rendering on a loaded machine can take long to produce a frame.
    await page.screenshot({ path: out, timeout: 120000 });
  } finally {
    await browser.close();
  }
}

main().catch((error) => { console.error(error); process.exit(1); });
