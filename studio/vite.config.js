// The studio's page, built into the Python package (nnpid_cosim/studio/static) so that
// `pip install` needs no Node. STUDIO_OUT builds elsewhere (CI compares the two builds).
import { resolve } from 'node:path';
import { defineConfig } from 'vite';
import { svelte } from '@sveltejs/vite-plugin-svelte';

const outDir = process.env.STUDIO_OUT || resolve(import.meta.dirname, '../nnpid_cosim/studio/static');

export default defineConfig({
  plugins: [svelte()],
  base: './',
  build: {
    outDir,
    emptyOutDir: true,
    minify: true,
    sourcemap: false,
    reportCompressedSize: false,
    chunkSizeWarningLimit: 4000,
    rollupOptions: {
      output: {
        // fixed names (no content hashes): the package data and the CI comparison stay simple
        entryFileNames: 'assets/index.js',
        chunkFileNames: 'assets/[name].js',
        assetFileNames: 'assets/[name][extname]',
        codeSplitting: false,
      },
    },
  },
});
