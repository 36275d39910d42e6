// Screenshots of viewer pages for the docs: node shot.mjs URL OUT.png [camera].
import { chromium } from 'playwright-core';
const [url, out, cam] = process.argv.slice(2);
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, args: ['--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--disable-background-networking'] });
const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
await page.goto(url);
await page.waitForFunction(() => window.selfplanView && window.selfplanView.frames() > 0);
if (cam) await page.evaluate((c) => window.selfplanView.camera(c), cam);
await page.waitForTimeout(300);
await page.screenshot({ path: out });
await browser.close();
