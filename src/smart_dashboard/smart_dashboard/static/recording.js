// SMART dashboard: the record button. Polls GET /api/recording once a second, POSTs start/stop.
(function () {
  'use strict';
  const button = document.getElementById('record');
  const badge = document.getElementById('record-status');
  let state = 'absent';

  function show(st) {
    state = st.state;
    const name = st.path ? st.path.split('/').pop() : '';
    let text = 'rec: ' + state, cls = 'badge';
    if (state === 'recording') {
      text = `● REC ${name}: ${st.written} msgs` + (st.dropped ? `, ${st.dropped} dropped` : '');
      cls = st.dropped ? 'badge warn' : 'badge bad';
    } else if (state === 'error') {
      text = 'rec error: ' + (st.error || '?');
      cls = 'badge bad';
    } else if (state === 'stopped') {
      text = `rec stopped: ${name} (${st.written} msgs, ${st.dropped} dropped)`;
      cls = 'badge ok';
    } else if (state === 'absent') {
      text = 'rec: no recorder';
    }
    badge.textContent = text;
    badge.className = cls;
    badge.title = st.path || st.message || 'the recorder';
    button.disabled = state === 'absent';
    button.textContent = state === 'recording' ? '■ stop rec' : '● record';
  }

  async function poll() {
    try {
      const resp = await fetch('/api/recording');
      show(await resp.json());
    } catch (err) {
      show({ state: 'absent', message: String(err) });
    }
  }

  button.addEventListener('click', async () => {
    button.disabled = true;
    try {
      const resp = await fetch('/api/recording', {
        method: 'POST', headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ action: state === 'recording' ? 'stop' : 'start' }),
      });
      const answer = await resp.json();
      badge.title = answer.message;
    } finally {
      await poll();
    }
  });

  poll();
  setInterval(poll, 1000);
})();
