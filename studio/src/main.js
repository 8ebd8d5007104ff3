// The studio's page: mounts the app (the canvas, or the results page with #results=FOLDER).
import { mount } from 'svelte';
import App from './App.svelte';
import './studio.css';

mount(App, { target: document.getElementById('app') });
