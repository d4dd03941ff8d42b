from mood_cli.cli.app import main

main()
