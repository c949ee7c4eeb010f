"""Running a live market: a chain to run on (chain), a folder of companies' robot and orderer
accounts and configs (folder), their OS processes (processes), one market session shared by a
run (live) and the end-to-end demo (demo). The demo, the dashboard's sandbox, the full-stack
experiment and the tests start markets only through here."""
